# @package _global_
# The local-optima atlas: python -m acopfbench -m experiment=atlas, then
# python -m acopfbench.atlas [report.sweep=<the sweep's parent run>] (reports/ATLAS.md).
# Every network of the Bukhsh et al. archive's table (files in $ACOPFBENCH_CASES/bukhsh,
# default ../shared/cases relative to the working directory, the repository root; case22loop and
# case118mod by their bundled names, the same networks with the files' own modifications applied)
# and the bundled case39, each through discovery, the labelled dataset and the methods: flat and
# random once (they do not train), lagrangian (faithful and diffbound), baker2020 (default mapping:
# labels), regression and lagrangian_relabel at local_frac 0 and 1 (0 only on case39, which has
# no local optimum). Reduced size, documented: 300 loads per network (270 training, 30 test),
# at most 200 epochs, no per-sample SOC certificate (the atlas certifies the global at nominal
# load itself, by acopfbench.certify.certificate), paired baseline flat only (its global rate is the atlas's
# "flat start" column). Networks ordered by size; select them by grid_point (index below) or by
# case as written after resolution. 175 jobs: besides the files as shipped, three networks
# as the archive's table describes them where the file differs (modify=..., acopfbench.grid.modify).
data:
  n_samples: 300
  certificate: false
  lagrangian_variants: [faithful, diffbound]
  lagrangian_solve: flat   # every target from the flat start, as reports/ATLAS.md was made (case118mod's default is continuation)
model:
  max_epochs: 200
solver:
  baselines: [flat]
grid:
  # WB2
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB2.m", method: flat, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB2.m", method: random, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB2.m", method: lagrangian, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB2.m", method: lagrangian, local_frac: 0.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB2.m", method: baker2020, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB2.m", method: regression, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB2.m", method: lagrangian_relabel, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB2.m", method: lagrangian, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB2.m", method: lagrangian, local_frac: 1.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB2.m", method: baker2020, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB2.m", method: regression, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB2.m", method: lagrangian_relabel, local_frac: 1.0}
  # WB3
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB3.m", method: flat, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB3.m", method: random, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB3.m", method: lagrangian, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB3.m", method: lagrangian, local_frac: 0.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB3.m", method: baker2020, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB3.m", method: regression, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB3.m", method: lagrangian_relabel, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB3.m", method: lagrangian, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB3.m", method: lagrangian, local_frac: 1.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB3.m", method: baker2020, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB3.m", method: regression, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB3.m", method: lagrangian_relabel, local_frac: 1.0}
  # WB5
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", method: flat, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", method: random, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", method: lagrangian, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", method: lagrangian, local_frac: 0.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", method: baker2020, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", method: regression, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", method: lagrangian_relabel, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", method: lagrangian, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", method: lagrangian, local_frac: 1.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", method: baker2020, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", method: regression, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", method: lagrangian_relabel, local_frac: 1.0}
  # LMBM3
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/LMBM3.m", method: flat, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/LMBM3.m", method: random, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/LMBM3.m", method: lagrangian, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/LMBM3.m", method: lagrangian, local_frac: 0.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/LMBM3.m", method: baker2020, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/LMBM3.m", method: regression, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/LMBM3.m", method: lagrangian_relabel, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/LMBM3.m", method: lagrangian, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/LMBM3.m", method: lagrangian, local_frac: 1.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/LMBM3.m", method: baker2020, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/LMBM3.m", method: regression, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/LMBM3.m", method: lagrangian_relabel, local_frac: 1.0}
  # WB5mod
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5mod.m", method: flat, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5mod.m", method: random, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5mod.m", method: lagrangian, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5mod.m", method: lagrangian, local_frac: 0.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5mod.m", method: baker2020, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5mod.m", method: regression, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5mod.m", method: lagrangian_relabel, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5mod.m", method: lagrangian, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5mod.m", method: lagrangian, local_frac: 1.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5mod.m", method: baker2020, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5mod.m", method: regression, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5mod.m", method: lagrangian_relabel, local_frac: 1.0}
  # WB5 with vm in [0.9, 1.1]: the archive's WB5mod (+-10 % voltage bounds)
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", modify: [{vm: [0.9, 1.1]}], method: flat, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", modify: [{vm: [0.9, 1.1]}], method: random, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", modify: [{vm: [0.9, 1.1]}], method: lagrangian, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", modify: [{vm: [0.9, 1.1]}], method: lagrangian, local_frac: 0.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", modify: [{vm: [0.9, 1.1]}], method: baker2020, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", modify: [{vm: [0.9, 1.1]}], method: regression, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", modify: [{vm: [0.9, 1.1]}], method: lagrangian_relabel, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", modify: [{vm: [0.9, 1.1]}], method: lagrangian, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", modify: [{vm: [0.9, 1.1]}], method: lagrangian, local_frac: 1.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", modify: [{vm: [0.9, 1.1]}], method: baker2020, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", modify: [{vm: [0.9, 1.1]}], method: regression, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/WB5.m", modify: [{vm: [0.9, 1.1]}], method: lagrangian_relabel, local_frac: 1.0}
  # case9mod
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", method: flat, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", method: random, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", method: lagrangian, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", method: lagrangian, local_frac: 0.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", method: baker2020, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", method: regression, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", method: lagrangian_relabel, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", method: lagrangian, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", method: lagrangian, local_frac: 1.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", method: baker2020, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", method: regression, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", method: lagrangian_relabel, local_frac: 1.0}
  # case9mod with Qmin = -3 MVAr, as the archive's table says (the file: -5)
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", modify: [{qmin: -3}], method: flat, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", modify: [{qmin: -3}], method: random, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", modify: [{qmin: -3}], method: lagrangian, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", modify: [{qmin: -3}], method: lagrangian, local_frac: 0.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", modify: [{qmin: -3}], method: baker2020, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", modify: [{qmin: -3}], method: regression, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", modify: [{qmin: -3}], method: lagrangian_relabel, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", modify: [{qmin: -3}], method: lagrangian, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", modify: [{qmin: -3}], method: lagrangian, local_frac: 1.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", modify: [{qmin: -3}], method: baker2020, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", modify: [{qmin: -3}], method: regression, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case9mod.m", modify: [{qmin: -3}], method: lagrangian_relabel, local_frac: 1.0}
  # case22loop
  - {case: "22", method: flat, local_frac: 0.0}
  - {case: "22", method: random, local_frac: 0.0}
  - {case: "22", method: lagrangian, local_frac: 0.0}
  - {case: "22", method: lagrangian, local_frac: 0.0, method.variant: diffbound}
  - {case: "22", method: baker2020, local_frac: 0.0}
  - {case: "22", method: regression, local_frac: 0.0}
  - {case: "22", method: lagrangian_relabel, local_frac: 0.0}
  - {case: "22", method: lagrangian, local_frac: 1.0}
  - {case: "22", method: lagrangian, local_frac: 1.0, method.variant: diffbound}
  - {case: "22", method: baker2020, local_frac: 1.0}
  - {case: "22", method: regression, local_frac: 1.0}
  - {case: "22", method: lagrangian_relabel, local_frac: 1.0}
  # case30loopmod
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case30loopmod.m", method: flat, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case30loopmod.m", method: random, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case30loopmod.m", method: lagrangian, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case30loopmod.m", method: lagrangian, local_frac: 0.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case30loopmod.m", method: baker2020, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case30loopmod.m", method: regression, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case30loopmod.m", method: lagrangian_relabel, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case30loopmod.m", method: lagrangian, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case30loopmod.m", method: lagrangian, local_frac: 1.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case30loopmod.m", method: baker2020, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case30loopmod.m", method: regression, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case30loopmod.m", method: lagrangian_relabel, local_frac: 1.0}
  # case39
  - {case: "39", method: flat, local_frac: 0.0}
  - {case: "39", method: random, local_frac: 0.0}
  - {case: "39", method: lagrangian, local_frac: 0.0}
  - {case: "39", method: lagrangian, local_frac: 0.0, method.variant: diffbound}
  - {case: "39", method: baker2020, local_frac: 0.0}
  - {case: "39", method: regression, local_frac: 0.0}
  - {case: "39", method: lagrangian_relabel, local_frac: 0.0}
  # case39mod1
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", method: flat, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", method: random, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", method: lagrangian, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", method: lagrangian, local_frac: 0.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", method: baker2020, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", method: regression, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", method: lagrangian_relabel, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", method: lagrangian, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", method: lagrangian, local_frac: 1.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", method: baker2020, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", method: regression, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", method: lagrangian_relabel, local_frac: 1.0}
  # case39mod1 at 0.9x its load (a second optimum there)
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", modify: [{load: 0.9}], method: flat, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", modify: [{load: 0.9}], method: random, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", modify: [{load: 0.9}], method: lagrangian, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", modify: [{load: 0.9}], method: lagrangian, local_frac: 0.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", modify: [{load: 0.9}], method: baker2020, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", modify: [{load: 0.9}], method: regression, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", modify: [{load: 0.9}], method: lagrangian_relabel, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", modify: [{load: 0.9}], method: lagrangian, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", modify: [{load: 0.9}], method: lagrangian, local_frac: 1.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", modify: [{load: 0.9}], method: baker2020, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", modify: [{load: 0.9}], method: regression, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod1.m", modify: [{load: 0.9}], method: lagrangian_relabel, local_frac: 1.0}
  # case39mod2
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod2.m", method: flat, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod2.m", method: random, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod2.m", method: lagrangian, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod2.m", method: lagrangian, local_frac: 0.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod2.m", method: baker2020, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod2.m", method: regression, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod2.m", method: lagrangian_relabel, local_frac: 0.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod2.m", method: lagrangian, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod2.m", method: lagrangian, local_frac: 1.0, method.variant: diffbound}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod2.m", method: baker2020, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod2.m", method: regression, local_frac: 1.0}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/bukhsh/case39mod2.m", method: lagrangian_relabel, local_frac: 1.0}
  # case118mod
  - {case: "118", method: flat, local_frac: 0.0}
  - {case: "118", method: random, local_frac: 0.0}
  - {case: "118", method: lagrangian, local_frac: 0.0}
  - {case: "118", method: lagrangian, local_frac: 0.0, method.variant: diffbound}
  - {case: "118", method: baker2020, local_frac: 0.0}
  - {case: "118", method: regression, local_frac: 0.0}
  - {case: "118", method: lagrangian_relabel, local_frac: 0.0}
  - {case: "118", method: lagrangian, local_frac: 1.0}
  - {case: "118", method: lagrangian, local_frac: 1.0, method.variant: diffbound}
  - {case: "118", method: baker2020, local_frac: 1.0}
  - {case: "118", method: regression, local_frac: 1.0}
  - {case: "118", method: lagrangian_relabel, local_frac: 1.0}
hydra:
  sweeper:
    _target_: hydra_plugins.acopfbench_sweeper.GridSweeper   # acopfbench/tracking/grid_sweeper.py
