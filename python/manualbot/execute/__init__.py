"""The executor: a task folder's manual + a demonstration + perception -> skills -> robot.

The robot side of the chain. :func:`manualbot.sim.trials.run_task` runs it on a task folder (a
path, or a shipped task's name: :func:`manualbot.task_folder.task_names`) in the MuJoCo
simulation, which is the world side and the only code that reads simulator state:

1. **instructions**: the folder's manual -> ``TaskPlan`` (``manualbot.instructions``);
2. **plan**: ``TaskPlan`` -> ``SkillPlan`` with the inferred pick-ups (``manualbot.plan``), every
   target grounded in the task's parts and objects by their words (:mod:`.grounding`);
3. **demonstration**: a gloved-hand RGB-D recording (rendered by the world-side demonstrator);
4. **tracking** -> ``HandTrajectory``; 5. **segmentation**; 6. **learning**: one DMP per segment,
   in the frame of the part or object it acts on, found in the demonstration's own scene
   (:mod:`.demo_scene`, :mod:`.motions`);
7. **perception**: the appliances found in the robot's depth frame by ICP of their models, the
   parts posed from the registered models, the loose objects by recognition (:mod:`.world_model`,
   :mod:`.perceive`), re-observed before every skill;
8. **execution**: each plan skill run by its entry in the skill registry (:mod:`.registry`), its
   motions DMP rollouts to the perceived goals -> IK -> joint trajectory -> robot backend;
9. **verification**: the task folder's checks on the simulator's state (world side).

Stages 1-6 are :func:`learn` (once); 7-9 are ``manualbot.sim.trials.execute_once`` (per trial;
``manualbot.sim.trials.evaluate``).
A stage that fails on its input stops the run with the reason in ``summary.json``.
"""

from __future__ import annotations

from manualbot.execute.grounding import Grounder, Grounding
from manualbot.execute.learning import Knowledge, learn
from manualbot.execute.registry import SKILLS
from manualbot.execute.stages import StageRecord, print_progress, to_json

__all__ = [
    "StageRecord", "Knowledge", "Grounder", "Grounding", "SKILLS", "learn",
    "print_progress", "to_json",
]
