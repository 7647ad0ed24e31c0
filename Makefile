# Regenerate the kept results (results/) with the shipped problems.
OPT := max_speed min_peak_moment min_energy max_speed_from_rest max_speed_limit_settings

.PHONY: results report validation reactive test bench
results:
	gaitopt simulate problems/paper_fig5.yaml --quiet
	for p in $(OPT); do gaitopt optimize problems/$$p.yaml --quiet || exit 1; done
	gaitopt optimize problems/pareto_speed_energy.yaml --jobs 2 --quiet

report:
	gaitopt report paper

validation:
	gaitopt report validation

# The paper under the reactive model (issue 13, items 4-5; README "Calibration and the
# reproduction report"). gaitopt calibrate exits 1 when a target is not met: that result is
# kept and tabulated, only exit 2 (bad input) stops.
REACTIVE_STARTS := calibrate_gait_head_p2 calibrate_gait_head_p0 calibrate_gait_head_m2 \
	calibrate_gait_p2 calibrate_fingait_p0
reactive:
	for p in $(REACTIVE_STARTS); do gaitopt calibrate problems/reactive/$$p.yaml \
		--out results/reactive/$$p --quiet; test $$? -le 1 || exit 1; done
	gaitopt calibrate problems/calibrate_paper_reactive.yaml --quiet \
		--write-robot problems/robots/ding2011_reactive.yaml; test $$? -le 1
	python -m gaitopt.reactive starts $(addprefix results/reactive/,$(REACTIVE_STARTS)) \
		results/calibrate_paper_reactive --out results/reactive/starts
	gaitopt optimize problems/max_speed_reactive.yaml --quiet
	python -m gaitopt.reactive max-speed results/max_speed results/max_speed_reactive \
		--out results/reactive/max_speed

test:
	python -m pytest -q -n auto --dist loadgroup

bench:
	python benchmarks/bench_simulate.py
	python benchmarks/bench_optimize.py
	python benchmarks/bench_sweep.py
