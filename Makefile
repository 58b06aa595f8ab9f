# codewheel: set-up and the two commands of the README.
#   make demo   build and run the main job on the committed demo
#   make test   format and lint checks, the API docs, then every test
# Both install the Debian packages the build needs when they are missing.

APT_PACKAGES := libopencv-dev libopencv-contrib-dev clang libclang-dev pkg-config libapriltag-dev
# The tests make variable-frame-rate and damaged videos with ffmpeg, and
# draw printed PDFs with poppler's pdftoppm.
APT_PACKAGES += ffmpeg poppler-utils
# The GStreamer reader (csrc/gst_shim.c) is compiled against GStreamer's
# headers and loads its libraries at run time; tests/live.rs and tests/gst.rs
# read pipelines (appsink, rawvideoparse, videoconvert, videotestsrc).
APT_PACKAGES += libgstreamer1.0-dev libgstreamer-plugins-base1.0-dev gstreamer1.0-plugins-base
# FFmpeg's headers for csrc/av_shim.c (videos are decoded and encoded with
# FFmpeg's C API; the libraries themselves are loaded at run time and come
# with the ffmpeg package).
APT_PACKAGES += libavformat-dev libavcodec-dev libavutil-dev libswscale-dev libavdevice-dev
TEST_APT_PACKAGES := chromium python3-pip
CARGO ?= cargo
# The port `fuse` listens on in the demo's two-camera part (127.0.0.1 only).
ARENA_PORT ?= 7449

.PHONY: deps build demo test bench lint clean

deps:
	@if ! pkg-config --exists opencv4 2>/dev/null || ! command -v clang >/dev/null 2>&1 \
	    || ! ls /usr/lib/llvm-*/lib/libclang*.so* >/dev/null 2>&1 \
	    || ! ls /usr/include/opencv4/opencv2/aruco.hpp >/dev/null 2>&1 \
	    || ! pkg-config --exists apriltag 2>/dev/null \
	    || ! pkg-config --exists libavformat libavcodec libavutil libswscale libavdevice 2>/dev/null \
	    || ! command -v ffmpeg >/dev/null 2>&1 \
	    || ! command -v pdftoppm >/dev/null 2>&1 \
	    || ! ls /usr/lib/*/gstreamer-1.0/libgstapp.so >/dev/null 2>&1 \
	    || ! pkg-config --exists gstreamer-1.0 gstreamer-app-1.0 gstreamer-video-1.0 2>/dev/null; then \
	  echo "installing system packages: $(APT_PACKAGES)"; \
	  SUDO=$$(command -v sudo >/dev/null 2>&1 && [ "$$(id -u)" != 0 ] && echo sudo); \
	  $$SUDO apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends $(APT_PACKAGES); \
	fi
	@# The tests' outside readers: headless Chromium plays the annotated mp4
	@# (tests/browser.rs), the Python mcap package reads interrupted
	@# recordings (tests/reliability.rs).
	@if ! command -v chromium >/dev/null 2>&1 || ! python3 -m pip --version >/dev/null 2>&1; then \
	  echo "installing system packages: $(TEST_APT_PACKAGES)"; \
	  SUDO=$$(command -v sudo >/dev/null 2>&1 && [ "$$(id -u)" != 0 ] && echo sudo); \
	  $$SUDO apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends $(TEST_APT_PACKAGES); \
	fi
	@python3 -c 'import mcap' 2>/dev/null || python3 -m pip install --quiet mcap 2>/dev/null \
	  || python3 -m pip install --quiet --break-system-packages mcap
	@# The outside ROS 2 listener of tests/ros2.rs: Zenoh's own Python package
	@# (router and subscriber) and rosbags (CDR reader, RIHS01 type hashes).
	@python3 -c 'import zenoh, rosbags.typesys' 2>/dev/null || python3 -m pip install --quiet eclipse-zenoh rosbags 2>/dev/null \
	  || python3 -m pip install --quiet --break-system-packages eclipse-zenoh rosbags
	@# The Foxglove client of tests/foxglove.rs: Node and the npm packages of tests/node.
	@if ! command -v npm >/dev/null 2>&1; then \
	  echo "installing system packages: nodejs npm"; \
	  SUDO=$$(command -v sudo >/dev/null 2>&1 && [ "$$(id -u)" != 0 ] && echo sudo); \
	  $$SUDO apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends nodejs npm || true; \
	fi
	@if command -v npm >/dev/null 2>&1 && ! cmp -s tests/node/package-lock.json target/node-foxglove/package-lock.json; then \
	  mkdir -p target/node-foxglove && cp tests/node/package.json tests/node/package-lock.json target/node-foxglove/ && \
	  (cd target/node-foxglove && npm ci --no-audit --no-fund --loglevel=error) || echo "npm could not install tests/node: tests/foxglove.rs will try again"; \
	fi

build: deps
	$(CARGO) build --release

# The main job on the committed demo: read the demo video (fixtures/demo) and
# compare with its truth, writing readings, an annotated video, an MCAP
# recording and an HTML report; then the sequence side: validate the
# committed encoders and print the 2x(10,2) tread (its own size, and on A4).
demo: build
	mkdir -p target/demo
	./target/release/codewheel read --out target/demo/readings.jsonl --annotate target/demo/annotated.mp4 --mcap target/demo/demo.mcap
	./target/release/codewheel report target/demo/readings.jsonl --truth fixtures/demo/truth.jsonl \
	    --rig fixtures/demo/rig.json --out target/demo/report.html
	./target/release/codewheel codebook check fixtures/codebooks/*.json
	./target/release/codewheel print --codebook fixtures/codebooks/2x10-2.json \
	    --radius 0.055 --width 0.012 \
	    --out target/demo/2x10-2.svg --out target/demo/2x10-2.pdf --out target/demo/2x10-2.png
	./target/release/codewheel print --codebook fixtures/codebooks/2x10-2.json \
	    --radius 0.055 --width 0.012 --paper a4 --out target/demo/2x10-2-a4.pdf
	@# Several cameras (fixtures/arena): locate both cameras from the floor
	@# tags, run a reader per camera publishing over Zenoh and `fuse` (a
	@# peer the readers reach on 127.0.0.1, no router), score the fused stream.
	for k in 0 1; do ./target/release/codewheel world locate fixtures/arena/cam$$k/video.mp4 --world fixtures/arena/world.yaml \
	    --calib fixtures/arena/cam$$k/calib.yaml --out target/demo/cam$$k-pose.yaml || exit 1; done
	./target/release/codewheel fuse --cameras cam0,cam1 --world fixtures/arena/world.yaml --out target/demo/fused.jsonl \
	    --zenoh-listen tcp/127.0.0.1:$(ARENA_PORT) --until-silent --duration 120 & fuse=$$!; \
	for k in 0 1; do ./target/release/codewheel read fixtures/arena/cam$$k/video.mp4 --rig fixtures/demo/rig.json \
	    --calib fixtures/arena/cam$$k/calib.yaml --camera-pose target/demo/cam$$k-pose.yaml --out target/demo/cam$$k.jsonl \
	    --ros2 --zenoh-connect tcp/127.0.0.1:$(ARENA_PORT) --ros2-wait 30 & eval "read$$k=$$!"; done; \
	wait $$read0 && wait $$read1 && wait $$fuse
	./target/release/codewheel compare fixtures/arena/truth.jsonl target/demo/fused.jsonl --rig fixtures/demo/rig.json

test: deps
	@command -v rustup >/dev/null 2>&1 && rustup component add rustfmt clippy >/dev/null 2>&1 || true
	$(CARGO) fmt --check
	$(CARGO) clippy --release --all-targets -- -D warnings
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --release --no-deps
	$(CARGO) test --release

bench: deps
	$(CARGO) bench

lint: deps
	$(CARGO) clippy --release --all-targets -- -D warnings

clean:
	$(CARGO) clean
