"""Automatic tuning of the parameters over virtual participants (``hsc tune``, docs/tuning.md).

- :mod:`hsc.tune.space`: the knobs a search may turn (the passivity gain relations kept by tying; a
  choice knob for the autonomy level);
- :mod:`hsc.tune.objectives`: what a batch of trials is scored by;
- :mod:`hsc.tune.search`: the Optuna search over a trial pool, resumable, writing ``best.toml``;
- :mod:`hsc.tune.validate`: the tuned set against the base set on held-out participants.
"""

from hsc.extras import require

require("tune", "hsc.tune")
require("study", "hsc.tune")

from hsc.tune.objectives import OBJECTIVES  # noqa: E402
from hsc.tune.search import TuneConfig, TuneSummary, run_tune  # noqa: E402
from hsc.tune.space import ChoiceKnob, Knob, SearchSpace, autonomy_knob, default_space, load_space  # noqa: E402

__all__ = ["OBJECTIVES", "ChoiceKnob", "Knob", "SearchSpace", "TuneConfig", "TuneSummary", "autonomy_knob",
           "default_space", "load_space", "run_tune"]
