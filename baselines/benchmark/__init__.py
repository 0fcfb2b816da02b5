"""``diffdrive-bench``: rank controllers on control quality, judged by trajectory deduction.

    diffdrive-bench                      # protocol v0, builtin controllers, into bench-out/
    diffdrive-bench --quick              # the same with fewer seeds and shorter episodes
    diffdrive-bench --controller my_pkg.my_module:MyController --workers 2
    diffdrive-bench paper                # the seed paper's 21,000-period replication

One module per job: ``protocol`` (what is run), ``records`` (the typed protocol, task and
result records and their JSON), ``controllers`` (specs to objects),
``episode`` (one episode), ``runner`` (supervised worker processes), ``ray_backend`` (episodes
as Ray tasks, ``--backend ray``), ``run`` (the output folder and the run), ``report`` (ranking,
JSON, Markdown), ``paper`` (the paper run), ``cli``.
"""

from baselines.benchmark.cli import main
from baselines.benchmark.controllers import BUILTINS, ControllerSpecError, load_controller
from baselines.benchmark.episode import evaluate_controller, run_episode
from baselines.benchmark.paper import run_paper
from baselines.benchmark.protocol import PROTOCOL_V0, PROTOCOL_V0_QUICK, protocol_text
from baselines.benchmark.report import render_markdown
from baselines.benchmark.run import DEFAULT_EPISODE_TIMEOUT, OutputFolderError, run_benchmark

__all__ = [
    "BUILTINS",
    "DEFAULT_EPISODE_TIMEOUT",
    "PROTOCOL_V0",
    "PROTOCOL_V0_QUICK",
    "ControllerSpecError",
    "OutputFolderError",
    "evaluate_controller",
    "load_controller",
    "main",
    "protocol_text",
    "render_markdown",
    "run_benchmark",
    "run_episode",
    "run_paper",
]
