"""attention: the visual attention system of Martín et al. (2021) on a pan-tilt head.

Clients (one per stimulus type) turn knowledge-graph events into attention points; the
server (:mod:`attention.server`) picks fixations with a policy (:mod:`attention.policies`)
and drives a head; :class:`AttentionSystem` is what a program embeds. The experiment
harness is :mod:`attention.trials`, which the runtime never imports. docs/design.md
("Attention") draws the layout.

The package imports nothing at load time, so ``import attention.kinematics`` stays cheap;
``attention.AttentionSystem``, ``attention.SystemStatus`` and ``attention.FaultPolicy`` load
on first use.
"""

_LAZY = {"AttentionSystem": "system", "SystemStatus": "system", "FaultPolicy": "faults"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
