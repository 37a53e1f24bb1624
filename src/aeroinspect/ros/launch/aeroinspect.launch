<launch>
  <!-- aeroinspect's node on a stereo pair (or one camera: right:=""), with RViz.
       roslaunch aeroinspect aeroinspect.launch calib:=/path/cam.yaml
       Every node option is also a private parameter: add <param name="..."/> below. -->
  <arg name="left" default="/cam0/image_raw"/>
  <arg name="right" default="/cam1/image_raw"/>
  <arg name="calib" default=""/>                  <!-- "": read the topics' camera_info -->
  <arg name="frontend" default="afe"/>
  <arg name="detect" default=""/>                 <!-- an AMCD ONNX file or checkpoint -->
  <arg name="slop" default="0.005"/>
  <arg name="camera_to_body" default="forward"/>
  <arg name="map_keyframes" default="200"/>
  <arg name="max_age" default="0.5"/>             <!-- s: an older pose is not published -->
  <arg name="rviz" default="true"/>
  <!-- the Python that has aeroinspect installed ("": python3 on the PATH, an activated venv) -->
  <arg name="python" default=""/>

  <node pkg="aeroinspect" type="aeroinspect_node" name="aeroinspect" output="screen" required="true"
        launch-prefix="$(arg python)"
        args="--left '$(arg left)' --right '$(arg right)' --calib '$(arg calib)'
              --frontend $(arg frontend) --slop $(arg slop) --camera-to-body $(arg camera_to_body)
              --map-keyframes $(arg map_keyframes) --max-age $(arg max_age)
              --detect '$(arg detect)'"/>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz"
        args="-d $(find aeroinspect)/rviz/aeroinspect.rviz"/>
</launch>
