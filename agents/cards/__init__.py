"""Model cards for the shipped policies, and their export to rl-zoo3's log folder.

``python -m agents.cards`` writes ``README.md`` (and ``validation.png`` where the run kept
a validation history) into every shipped policy folder, ``agents/data/**/model.zip``'s
folder (``sources.SHIPPED_FOLDERS``, from the tuner registry): ``ppo/s1`` .. ``s5``,
``student_mpc/s1`` .. ``s5``, ``ppo_rig/s1`` .. ``s5`` and ``residual_mpc/s1`` .. ``s5``.
``python -m agents.cards --check`` exits 1 if a card on disk is not what it would write.

A card has the layout rl-zoo3 and huggingface_sb3 give theirs: YAML front matter
(``library_name``, ``tags``, ``model-index`` with the benchmark's mean reward and time in
zone), then the algorithm, hyperparameters, env options, usage and, beyond theirs, the
training's steps and wall time, the validation curve, the benchmark's figures with their
95 % intervals and the limits the docs record.  Every figure is read from the folder's
files and the committed benchmark snapshot ``docs/data/`` (:mod:`agents.cards.sources`);
none is typed into the text.

``python -m agents.cards zoo-export RUN --out DIR`` writes a run in the log layout
``rl_zoo3.enjoy`` loads (:mod:`agents.cards.zoo`).

This package sits above ``agents.benchmark`` in the layers (pyproject's import-linter
contracts): it reads run folders (``agents.runs``) and the benchmark's output files, and
nothing below imports it.
"""
