"""Analyses of why residual action prediction works: interventions, probes, information."""

from .intervention import intervene_history, toy_intervention_change

__all__ = ["intervene_history", "toy_intervention_change"]
