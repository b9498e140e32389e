# `quadfail compare ddpg_dr_still`: the still-air cases of config/compare/paper.yaml and robustness.yaml
# that the shipped DDPG policy passes, each policy file in turn (QUADFAIL_DDPG_POLICY=<policy.pt>); the
# scenarios' own success (inside +- band_m the whole run). See config/compare/ddpg_dr.yaml.
name: ddpg_dr_still
description: DDPG with and without domain randomisation, the paper's and the robustness suite's cases
controllers: [ddpg]
groups:
  - {name: nominal, scenarios: [nominal]}
  - {name: table3, scenarios: ["table3/*"]}
  - {name: random_1000, scenarios: [random_1000]}
  - {name: detected, scenarios: ["detection/total_loss_rotor*"]}
  - {name: landing, scenarios: [landing]}
  - {name: noise, scenarios: [robustness/noise]}
  - {name: mass +10 %, scenarios: [robustness/mass_plus10]}
  - {name: mass -10 %, scenarios: [robustness/mass_minus10]}
  - {name: inertia +10 %, scenarios: [robustness/inertia_plus10]}
  - {name: inertia -10 %, scenarios: [robustness/inertia_minus10]}
  - {name: partial 0.3, scenarios: [robustness/partial_030]}
  - {name: partial 0.5, scenarios: [robustness/partial_050]}
  - {name: partial 0.7, scenarios: [robustness/partial_070]}
  - {name: partial 0.9, scenarios: [robustness/partial_090]}
  - {name: climb, scenarios: [robustness/climb]}
  - {name: forward flight, scenarios: [robustness/forward]}
