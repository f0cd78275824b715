# Every target sets up what it needs (the venv, the interfaces, the AVR toolchain).
# See README.md. Variables: BAG=<bag folder> for `make analyze`, RUN=<name> for `make demo`,
# FAULTS=<groups> (kill,fault,split,hil) and ONLY=<case name part> for `make faults`.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
MISSION ?= src/vbs_bringup/vbs_bringup/missions/default_dive.yaml
BAG ?=
FAULTS ?= kill,fault,split,hil
ONLY ?=

.PHONY: venv demo test test-long faults lint report firmware analyze bench bench-control bench-stop bench-hold colcon lock clean

venv:
	@scripts/setup_venv.sh

demo: venv
	$(PY) -m vbs_bringup.launcher --mission $(MISSION) --sim-time $(if $(RUN),--run-name $(RUN),)

test: venv
	scripts/run_tests.sh

# the tests marked long (pytest -m long): the HIL mission through the firmware in simavr, the
# fault matrix's quick case, the colcon workspace, the killed node's shared memory, a replay
# at double rate, two launchers side by side; `make test` leaves them out (10 minutes, 2 cores)
test-long: venv
	scripts/run_tests.sh -m long

# the fault matrix (issue 10): every case on its own ROS domain (203-232, clear of the test suite's 100-202), local traffic only;
# runs/faults/fault_matrix.md is the table. The HIL case needs the firmware (and simavr).
faults: venv firmware
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(PY) -m vbs_bringup.fault_matrix --out runs/faults \
	    --groups $(FAULTS) $(if $(ONLY),--only $(ONLY),)

lint: venv
	$(VENV)/bin/ruff check src tests bench

report: venv
	$(PY) -m vbs_sim.report --out report

firmware:
	scripts/setup_avr.sh
	$(MAKE) -C src/vbs_uno/firmware

analyze: venv
	@test -n "$(BAG)" || { echo "usage: make analyze BAG=runs/<run name>"; exit 2; }
	$(PY) -m vbs_bringup.analyze $(BAG)

bench: venv
	$(PY) bench/run_all.py

bench-control: venv
	$(PY) bench/bench_control.py

# the stopping-distance envelope's trade-off (max_stop_distance_m: arrival vs a cancel's stop)
bench-stop: venv
	$(PY) bench/bench_stop_envelope.py

# the depth hold's trade-off (hold.band_m: hold RMS vs valve edges a minute, and the approach's share)
bench-hold: venv
	$(PY) bench/bench_hold_band.py

# src/ built with colcon into build/colcon/ (--merge-install): install/lib/<pkg>/<executable>
colcon: venv
	scripts/colcon_build.sh

lock: venv
	$(VENV)/bin/pip freeze --exclude-editable | grep -v '^vbs' > requirements/constraints.txt

clean:
	rm -rf build report bench/results
