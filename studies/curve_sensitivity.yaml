# Curve sensitivity: paper 1's pick and place with the edge curve's energy
# limit E_max from 0.1 to 1.0 J. The scenario's curve (Kirschner et al.'s edge contact on an
# unconstrained upper arm / torso, E_max = 0.2 J, m_H = 40 kg) is replaced by the same
# transfer-energy curve with E_max as a parameter ({type: energy}: identical at 0.2 J), then
# every controller of `safemotion compare` runs on every E_max.
#   safemotion sweep studies/curve_sensitivity.yaml      -> results/curve_sensitivity/
# With one core per worker (the default: as many workers as cores) each point's OCP runs its
# starts one after another; with --workers C/2 on C cores it forks them (planner.multistart).
name: curve_sensitivity
description: >-
  pick_place_iiwa with the edge curve's E_max from 0.1 to 1.0 J: cycle time and unsafe
  samples of nominal, smu, smu+massmin, toppra+qp and ocp+qp.
base: ../scenarios/pick_place_iiwa.yaml
overrides:
  curves.edge_upper_arm: {type: energy, E_max_J: 0.2, m_H_kg: 40.0}
axes:
  - name: E_max_J
    path: curves.edge_upper_arm.E_max_J
    linspace: {start: 0.1, stop: 1.0, num: 10}
methods: [nominal, smu, smu+massmin, toppra+qp, ocp+qp]
plot:
  - cycle_time_s
  - unsafe_samples
  - cycle_time_s[ocp+qp] / cycle_time_s[smu+massmin]
