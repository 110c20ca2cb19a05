# physguide: pip-mode entry points. `make demo` and `make test` set up
# everything they need (make setup) on first use.
PY := .venv/bin/python
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export FASTDDS_DEFAULT_PROFILES_FILE ?= $(CURDIR)/physguide_bringup/config/fastdds_localhost.xml
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp

.PHONY: setup setup-train demo test train bench clean help

help:
	@echo "make setup   create .venv with ROS 2 Kilted wheels and pinned deps, build physguide_msgs"
	@echo "make demo    run the main job on the embedded sample input (writes build/demo/)"
	@echo "make test    run every test (unit, DDS integration, bag round trips, launch tests where installed)"
	@echo "make train   train the shipped models on build/data (physguide data build first) and export them"
	@echo "make bench   run the benchmarks and write build/bench/*.json"
	@echo "make clean   remove build/ (keeps .venv)"

setup:
	@bash tools/setup.sh

# the training extras (torch, onnx) on top: for training, export and the tests that train
setup-train:
	@PHYSGUIDE_TRAIN=1 bash tools/setup.sh

demo: setup
	$(PY) -m physguide_bringup.cli demo --out build/demo

# The shipped models' recipe (about 41 min here: the encoder stages 16, the denoiser 25): the encoder on 2D alone (40 epochs), then 16
# epochs from it with the detector's 3D keypoints in half of the windows, then the denoiser.
train: setup-train
	$(PY) -m physguide_bringup.cli train encoder --landmark-rate 0 --out build/models_2d
	$(PY) -m physguide_bringup.cli train encoder --init build/models_2d/encoder.pt --epochs 16 --lr 3e-4
	$(PY) -m physguide_bringup.cli train denoiser --epochs 96 --cache-windows 4000
	$(PY) -m physguide_bringup.cli train export

# pytest exits 5 when it collects no tests: that is a failure here.
test: setup-train
	@$(PY) -m pytest; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests" >&2; exit 1; fi; exit $$rc

# The benchmarks' fixed subset of the test split: its 17 clips outside cmu_more (CMU 7 and 94,
# Meta's fair1 captures; 3,481 frames), so that `make bench` stays bounded as the data grows.
# `physguide eval --split test` without --clips scores the whole split.
BENCH_CLIPS := cmu_iclone CreativeInquiry facebookresearch

# one BLAS thread: the tracker and retargeting figures are for one core
bench: setup
	@mkdir -p build/bench
	$(PY) -m physguide_bringup.cli bench dds --json build/bench/dds.json
	$(PY) -m physguide_bringup.cli data build --out build/data --no-progress --summary > build/bench/data_build.txt
	OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 \
	  $(PY) -m physguide_bringup.cli bench tracker --data build/data --json build/bench/tracker.json --no-progress \
	  --clips $(BENCH_CLIPS)
	OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 \
	  $(PY) -m physguide_bringup.cli bench retarget --data build/data --json build/bench/retarget.json --no-progress \
	  --clips $(BENCH_CLIPS)
	$(PY) -m physguide_bringup.cli eval --split test --data build/data --json build/bench/eval.json \
	  --plots build/bench/eval_plots --no-progress --clips $(BENCH_CLIPS)
	rm -rf build/bench/synth_94_01
	$(PY) -m physguide_bringup.cli data synth --clip 94_01 --data build/data -o build/bench/synth_94_01 --seed 1
	OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 $(PY) -m physguide_bringup.cli bench graph \
	  --bag build/bench/synth_94_01 --body "$$($(PY) -c 'import json; r = json.load(open("build/data/index.json")); \
	  print("build/data/bodies/" + next(c["body"] for c in r["clips"] if c["clip"].endswith("94_01")) + ".json")')" \
	  --json build/bench/graph.json
	OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 $(PY) -m physguide_bringup.cli bench soak --minutes 10 --rate 2 \
	  --json build/bench/soak.json

clean:
	rm -rf build
