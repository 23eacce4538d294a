"""The paper's material: its two experiments rebuilt (Ghalamzan et al., ICRA 2015, section V).

- :mod:`lfd.paper.scenarios`: seeded generators of the experiments' demonstrations (the corridor
  pick and place, the sweep, a 3-D reach), with the reward that made them;
- :mod:`lfd.paper.baselines`: the methods the experiments compare with (the GMR nominal, the
  DMP alone, movement_primitives' DMP with an obstacle coupling term);
- :mod:`lfd.paper.experiments`: the experiments end to end (scenario, fit, scores, baseline
  table, figures); ``python -m lfd.paper.experiments corridor|sweep``.

They use the public lfd API only; lfd's own modules do not import them (except the CLI's
``lfd demo``). ``lfd.plot`` stays general: it draws any fitted model (the CLI's ``plot`` and
``reproduce --plot`` use it on user models).
"""

from . import baselines, experiments, scenarios

__all__ = ["scenarios", "baselines", "experiments"]
