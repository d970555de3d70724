"""Rerun review of episodes: the only package of ua_sumo that imports rerun."""

from ua_sumo.viz.recording import record_episode

__all__ = ["record_episode"]
