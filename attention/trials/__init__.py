"""The experiment harness: scenario files, simulated trials, lower bounds, the paper's
experiments and their figures, and the bundled scenes (``scenarios/*.toml``).

It sits on top of the runtime and reaches it by injection (a scenario is an
:class:`attention.scene.Scene`); nothing in the runtime imports it. Import what you need
from its modules: :mod:`.scenario_file` (load, validate, ``scenario_path``),
:mod:`.scenario`, :mod:`.simulate`, :mod:`.bounds`, :mod:`.experiments`, :mod:`.figures`.
"""
