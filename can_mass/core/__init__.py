"""The pure service core: frames in, frames out, on sample time.

* :mod:`~can_mass.core.pipeline`: align checked samples by SampleIndex, bridge short
  gaps, one batched estimator step per sample, judge each corner's status;
* :mod:`~can_mass.core.node`: CAN frames in (checked by the wire's FrameChecker),
  estimate and diagnostic frames out; the same for the live daemon and for replay;
* :mod:`~can_mass.core.plausibility`: samples no suspension makes, and a second sender
  on one sensor ID, kept from the pipeline;
* :mod:`~can_mass.core.state`: what is saved across a restart, and the atomic file.

No bus, no clock, no argparse, no printing: the runtime around it is
:mod:`can_mass.services`.
"""
