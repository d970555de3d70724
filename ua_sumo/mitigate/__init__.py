"""Mitigation in the loop's mitigation slot: the brake assist of section 2.5.2 (Fig. 2.21)."""

from ua_sumo.mitigate.brake_assist import BrakeAssist, BrakeAssistParams

__all__ = ["BrakeAssist", "BrakeAssistParams"]
