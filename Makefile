# pneumatic_axis: the README's commands. Each target does the set-up it needs (idempotent).
SHELL := /bin/bash
RUN := bash tools/with_env.sh

.PHONY: setup build test demo bench study clean

setup build:
	@bash tools/setup.sh

test: setup
	@$(RUN) python -m pytest $(PYTEST_ARGS)

demo: setup
	@$(RUN) bash tools/demo.sh

bench: setup
	@$(RUN) ros2 run pneumatic_eval bench $(BENCH_ARGS)

# The default robustness study (config/study.yaml) into $(STUDY_OUT); re-run: it resumes.
STUDY_OUT ?= study_out
study: setup
	@$(RUN) ros2 run pneumatic_eval study config/study.yaml --out $(STUDY_OUT) $(STUDY_ARGS)

clean:
	rm -rf build install log

# Issue 14's workflow on the emulated hidden axis (test/identification/hidden_axis.yaml): record
# the excitation over ROS, identify, the parameter and three-way tables as markdown on stdout.
# Figures into docs/figures/identification_*.png: IDENTIFY_ARGS='--figures docs/figures'.
.PHONY: identify-demo
identify-demo: setup
	@$(RUN) python tools/identification_demo.py $(IDENTIFY_ARGS)
