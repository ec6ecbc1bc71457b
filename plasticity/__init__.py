"""Plasticity rules and protocols (spec section 4)."""

from .rules import ALWAYS, OFF_ON, PROTOCOLS, RULES, Rule, get_rule, protocol_code, register_rule

__all__ = [
    "ALWAYS",
    "OFF_ON",
    "PROTOCOLS",
    "RULES",
    "Rule",
    "get_rule",
    "protocol_code",
    "register_rule",
]
