"""Where frames come from: image files, folders, videos and generated scenes."""
