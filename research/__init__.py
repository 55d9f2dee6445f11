"""Research scripts on the viewpoint task: measurements, not tests, each a script with ``main(argv)``.
They use berry as a library and are not part of it (not installed); run them from a checkout.

Run one with ``python -m research.NAME --help``:

- ``first_moves``: an agent checkpoint's first action at j0 on the validation plants (does it stay on a
  rewarded start view, does its first move depend on what it sees?).
- ``imitate``: behaviour cloning on planner demonstrations: can an actor aim its first move from the
  observation alone?
- ``path_teacher``: the "path" planner's search path as a scripted policy on the evaluation plants
  (the teacher of ``berryrl train --demo-planner path``).
- ``select_snapshot``: the best of a run's agent snapshots on the validation plants (by return, the paper's
  two claims or steps to the first reward).
- ``field_learning_curve``: the default detector fine-tuned on N real field photos, from its synthetic
  pre-training or from scratch, at one budget of images seen (chosen on the validation photos).
- ``first_reward_bound``: the fewest steps to a first reward an omniscient planner needs on the
  evaluation plants, beside eval results.

Importing this package imports none of them (nor torch).
"""
