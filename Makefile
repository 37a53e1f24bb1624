# Two commands set up everything on a fresh machine: `make demo` and `make test`.
SHELL := /bin/bash
PYTHON ?= python3.11
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-loaded fuzz bench bench-detect bench-detect-env lint install clean

install: $(STAMP)

$(STAMP): pyproject.toml apt-packages.txt
	@pkgs="$$(sed -e 's/#.*//' apt-packages.txt | tr -s ' \n' ' ')"; \
	missing="$$(for p in $$pkgs; do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done | tr '\n' ' ')"; \
	if [ -n "$${missing// /}" ]; then \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	  else echo "not root: make sure these Debian packages are installed: $$missing"; fi; \
	fi
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -e '.[dev,scale]'
	@# Debian's ROS 1 (rospy and its messages) seen by the venv, after its own packages
	echo /usr/lib/python3/dist-packages > "$$($(PY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/aeroinspect-ros.pth"
	touch $(STAMP)

demo: $(STAMP)
	MPLBACKEND=Agg MUJOCO_GL=egl $(VENV)/bin/aeroinspect demo -o out/demo

test: $(STAMP)
	RAY_USAGE_STATS_ENABLED=0 MPLBACKEND=Agg MUJOCO_GL=egl $(PY) -m pytest

# the suite with every core busy with another process (tests must hold on a loaded machine)
test-loaded: $(STAMP)
	@$(PY) tests/cpu_load.py --seconds 5400 & load=$$!; \
	MPLBACKEND=Agg MUJOCO_GL=egl $(PY) -m pytest $(ARGS); status=$$?; \
	kill $$load; exit $$status

# the parsers' fuzz targets with a large, fresh budget (make test runs a fixed 40 each)
fuzz: $(STAMP)
	AEROINSPECT_FUZZ_EXAMPLES=$${EXAMPLES:-2000} $(PY) -m pytest -q tests/fuzz

bench: $(STAMP)
	MPLBACKEND=Agg $(PY) benchmarks/enhance.py --check
	MPLBACKEND=Agg $(PY) benchmarks/enhance_repeatability.py
	MPLBACKEND=Agg $(PY) benchmarks/features.py
	MPLBACKEND=Agg $(PY) benchmarks/features_dark.py
	MPLBACKEND=Agg $(PY) benchmarks/slam.py
	MPLBACKEND=Agg MUJOCO_GL=egl $(PY) benchmarks/sim.py
	MPLBACKEND=Agg $(PY) benchmarks/onboard.py
	MPLBACKEND=Agg $(PY) benchmarks/keypoints.py
	MPLBACKEND=Agg MUJOCO_GL=egl $(PY) benchmarks/learned_vo.py

# AMCD against YOLOv8n (issue 6): Ultralytics lives in its own virtualenv, because it
# replaces opencv-python-headless with opencv-python.
YOLO_VENV := benchmarks/.venv-yolo
bench-detect-env:
	test -x $(YOLO_VENV)/bin/python || $(PYTHON) -m venv $(YOLO_VENV)
	$(YOLO_VENV)/bin/pip install -q torch==2.14.1 torchvision==0.29.1 ultralytics==8.4.190 onnx==1.23.1 onnxruntime==1.30.0

bench-detect: $(STAMP) bench-detect-env
	MPLBACKEND=Agg $(PY) benchmarks/detect.py --yolo-python $(YOLO_VENV)/bin/python

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/ruff format --check src tests benchmarks
	$(VENV)/bin/lint-imports

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache
