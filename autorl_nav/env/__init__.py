"""The navigation environments: the JAX core (env.NavEnv), its Gymnasium adapters (gym), the observation layout."""

from autorl_nav.env.config import ObservationLayout, observation_layout

__all__ = ["ObservationLayout", "observation_layout"]
