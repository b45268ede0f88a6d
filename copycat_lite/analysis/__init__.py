"""Analyses of why residual action prediction works: interventions, probes, attention maps.

* :mod:`.intervention` - ``do(o~_t) = [o_t, ..., o_t]`` and the behaviour change it causes
  (the paper's metric on the toy world, a continuous analogue on MuJoCo-Image);
* :mod:`.probe` - 2-layer MLP probes of ``a_{t-1}`` (and ``a_t``) from frozen features;
* :mod:`.attention` - Grad-CAM (captum) on the last convolutional layer, and the share of
  attribution that falls inside a mask, against chance;
* :mod:`.lead` - the toy world's validation frames replayed with the lead car's pixel mask,
  and the share of attribution that falls on the lead car;
* :mod:`.memory` - OURS's policy with its memory feature ``m_t`` taken away (zeros, or
  another state's), in closed and open loop (notebook 01).

Taught in ``notebooks/05_intervention_and_probe.ipynb`` and ``notebooks/06_attention_maps.ipynb``.
"""

from .intervention import (
    continuous_intervention_change,
    expert_residual_scale,
    intervene_history,
    reads_history,
    toy_intervention_change,
)

__all__ = ["continuous_intervention_change", "expert_residual_scale", "intervene_history", "reads_history",
           "toy_intervention_change"]
