"""The methods: a policy protocol, the demonstrations they act from, and their registry.

::

    from remobot_ros.policies import get_method, PolicyRecipe
    spec = get_method("vinn")                 # MethodSpec: title, options, make, train
    recipe = PolicyRecipe(spec, demos, options=spec.config(k=5), seed=0)
    policy = recipe.build()                   # reset() / act(feature) -> primitive id

The built-in methods, one registration each (:data:`BUILTIN_METHODS`):

=============  ==================  =========  ==================================================
name           title               options    what
=============  ==================  =========  ==================================================
``remobot``    ReMoBot             remobot    the paper's rule (retrieval core)
``dtw``        ReMoBot (DTW)       remobot    DTW instead of OT in the filter
``no_traj``    w/o Traj Sim.       remobot    no trajectory filter
``no_action``  w/o Act Sim.        remobot    no action score
``state_only`` State Only          remobot    the nearest state's action
``vinn``       VINN                vinn       k-NN vote (:mod:`.vinn`)
``vinn_byol``  VINN (BYOL)         vinn_byol  k-NN vote over a BYOL encoder (:mod:`.vinn_byol`)
``diffusion``  Diffusion Policy    diffusion  a denoiser on frames (:mod:`.diffusion`)
``gsr``        GSR                 gsr        graph search, relabel, clone (:mod:`.gsr`)
``baku``       BAKU                baku       a causal transformer of chunks (:mod:`.baku`)
``bc``         BC                  bc         an MLP trained here (:mod:`.bc`)
=============  ==================  =========  ==================================================

Adding one is a module with its options dataclass and ``make`` (and ``train`` if it
trains), plus its line in :data:`BUILTIN_METHODS`, or a :func:`register_method` call
(``CONTRIBUTING.md``). Importing this package imports neither torch nor POT.
"""

from __future__ import annotations

from remobot_ros.policies import baku, bc, diffusion, gsr, remobot, vinn, vinn_byol
from remobot_ros.policies.demos import DemoSet
from remobot_ros.policies.recipe import PolicyRecipe
from remobot_ros.policies.registry import (
    FEATURES,
    FRAMES,
    REFERENCE_METHOD,
    TRAINED_ENCODER,
    EncoderChoice,
    MethodOptions,
    MethodSpec,
    Policy,
    get_method,
    method_names,
    method_option,
    option_groups,
    parse_methods,
    register_method,
    title,
    unregister_method,
)

#: The built-in methods, in the order of the paper's tables.
BUILTIN_METHODS: tuple[MethodSpec, ...] = (
    remobot.spec("remobot", "ReMoBot", "the paper's method: retrieval, OT filter, action score"),
    remobot.spec("dtw", "ReMoBot (DTW)", "ReMoBot with DTW as the trajectory distance"),
    remobot.spec("no_traj", "w/o Traj Sim.", "ReMoBot without the trajectory filter"),
    remobot.spec("no_action", "w/o Act Sim.", "ReMoBot without the action score"),
    remobot.spec("state_only", "State Only", "the action of the nearest demonstration state"),
    vinn.SPEC,
    vinn_byol.SPEC,
    diffusion.SPEC,
    gsr.SPEC,
    baku.SPEC,
    bc.SPEC,
)
for _spec in BUILTIN_METHODS:
    register_method(_spec)

__all__ = [
    "BUILTIN_METHODS",
    "FEATURES",
    "FRAMES",
    "REFERENCE_METHOD",
    "TRAINED_ENCODER",
    "DemoSet",
    "EncoderChoice",
    "MethodOptions",
    "MethodSpec",
    "Policy",
    "PolicyRecipe",
    "get_method",
    "method_names",
    "method_option",
    "option_groups",
    "parse_methods",
    "register_method",
    "title",
    "unregister_method",
]
