"""hope-train and hope-predict (also `python -m hope_model.cli train|predict ...`, e.g. under torchrun)."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import logging
import sys
from dataclasses import dataclass

import click

from occflow_data.cli.errors import EXIT_BAD_INPUT, Command, Group, ToolError, debug_option

from .model.registry import PRESETS, list_models
from .training.train_config import DEFAULT_MAX_STEPS, TrainConfig, config_from_dict


class HopeCommand(Command):
    """hope-train / hope-predict: one error line and an exit code (docs/BAD_INPUT.md); the model layers say
    "bad input" with ValueError (a config key, a checkpoint that is not one, ensemble weights), so it means exit 1."""

    user_errors = (ValueError,)

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except RuntimeError as e:  # torch's word for weights (a --pretrained file, a checkpoint) of another model
            if not str(e).startswith("Error(s) in loading state_dict"):
                raise
            raise ValueError(f"the weights given do not fit the model ({' '.join(str(e).split())[:400]}); check "
                             "--pretrained and the model options") from e


class HopeGroup(Group):
    user_errors = (ValueError,)

@dataclass(frozen=True)
class TrainFlag:
    """One hope-train option: its click declaration, the TrainConfig field it sets ("section.field" or "field"),
    and its help; the default shown in --help is read from TrainConfig, so it is written nowhere else."""

    decl: str
    field: str
    help: str
    kwargs: dict = dataclasses.field(default_factory=dict)

    @property
    def dest(self) -> str:
        """The click parameter name (--max-steps -> max_steps, --amp/--no-amp -> amp)."""
        return self.decl.split("/")[0].lstrip("-").replace("-", "_")


TRAIN_FLAGS = (
    TrainFlag("--shards", "data.shards", "Training dataset directory (occflow-data rasterize output, zarr or "
              "webdataset); repeat to train on several as one (same grid and schema), e.g. WOMD training and "
              "validation.", {"multiple": True}),
    TrainFlag("--val-shards", "data.val_shards", "Validation dataset directory (challenge metrics, best.pt, greedy "
              "SWA)."),
    TrainFlag("--variant", "model.variant", "HOPE-Swin, HOPE-3D or RegNet alone (Table 2's early rows).",
              {"type": click.Choice(list_models())}),
    TrainFlag("--preset", "model.preset", "Model size.", {"type": click.Choice(list(PRESETS))}),
    TrainFlag("--max-steps", "max_steps", "Optimizer steps of the main (cosine) phase.", {"type": int}),
    TrainFlag("--epochs", "epochs", "Or the main phase in epochs (passes over the training data).", {"type": int}),
    TrainFlag("--data-fraction", "data.fraction", "Train on this fixed share of the scenarios (Table 2: 0.1), "
              "chosen by a hash of their ids.", {"type": float}),
    TrainFlag("--out", "out", "Run directory: config.json, metrics.jsonl, last.pt, best.pt, swa.pt."),
    TrainFlag("--batch-size", "data.batch_size", "Samples per rank and step.", {"type": int}),
    TrainFlag("--num-workers", "data.num_workers", "DataLoader worker processes per rank.", {"type": int}),
    TrainFlag("--lr", "optim.lr", "Peak AdamW learning rate.", {"type": float}),
    TrainFlag("--weight-decay", "optim.weight_decay", "AdamW weight decay.", {"type": float}),
    TrainFlag("--warmup-steps", "optim.warmup_steps", "Linear warmup steps before the cosine.", {"type": int}),
    TrainFlag("--grad-clip", "optim.grad_clip", "Max gradient norm, 0 = off.", {"type": float}),
    TrainFlag("--swa-epochs", "swa.epochs", "Epochs of greedy SWA after the main phase (needs --val-shards).",
              {"type": int}),
    TrainFlag("--swa-lr", "swa.lr", "Constant learning rate of the SWA phase.", {"type": float}),
    TrainFlag("--resume/--no-resume", "resume", "Continue from OUT/last.pt if it exists."),
    TrainFlag("--device", "device", "auto, cpu, cuda or cuda:N."),
    TrainFlag("--amp/--no-amp", "amp", "Mixed precision on GPU (bf16, or fp16 with loss scaling)."),
    TrainFlag("--channels-last/--no-channels-last", "channels_last", "channels_last memory format (GPU "
              "convolutions)."),
    TrainFlag("--log-every", "log_every", "Steps between metrics.jsonl lines.", {"type": int}),
    TrainFlag("--eval-every", "eval_every", "Steps between validations, 0 = end of main phase only.", {"type": int}),
    TrainFlag("--ckpt-every", "ckpt_every", "Steps between last.pt checkpoints.", {"type": int}),
    TrainFlag("--max-eval-samples", "data.max_eval_samples", "Validate on the first N samples only.", {"type": int}),
    TrainFlag("--seed", "seed", "Seed of weights, data order and latent samples.", {"type": int}),
    TrainFlag("--deterministic/--no-deterministic", "deterministic", "torch.use_deterministic_algorithms(True)."),
    TrainFlag("--record-samples/--no-record-samples", "data.record_samples", "Each rank logs its batches' scenario "
              "ids to OUT/samples-rank<r>.jsonl."),
)
_FLAG_FIELDS = {f.dest: f.field for f in TRAIN_FLAGS}


def _config_default(path: str):
    """TrainConfig's default of "section.field" or "field" (max_steps: what a config without steps or epochs runs)."""
    if path == "max_steps":
        return DEFAULT_MAX_STEPS
    obj = TrainConfig()
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def train_flag_options(fn):
    """Decorate `fn` with one click option per TRAIN_FLAGS entry; None = not given (the config file's value stays)."""
    for flag in reversed(TRAIN_FLAGS):
        default = _config_default(flag.field)
        is_switch = "/" in flag.decl
        shown = "" if is_switch or default in (None, "", ()) else f"  [default: {default}]"
        extra = {"default": None} if is_switch else {}
        fn = click.option(flag.decl, flag.dest, help=flag.help + shown, **extra, **flag.kwargs)(fn)
    return fn


def _load_config_file(name_or_path: str) -> dict:
    from .config_files import load_config

    try:
        return load_config(name_or_path)
    except ValueError as e:
        raise click.BadParameter(str(e), param_hint="--config") from e


def _parse_override(text: str) -> tuple[str, object]:
    if "=" not in text:
        raise click.BadParameter(f"--model-option takes KEY=VALUE (VALUE as JSON), got {text!r}")
    key, value = text.split("=", 1)
    try:
        return key.strip(), json.loads(value)
    except json.JSONDecodeError:
        return key.strip(), value


def _section(d: dict, name: str, what: str = "config ") -> dict:
    """d[name], a dict (created if missing): flags are merged into it; ValueError if the config file made it
    something else."""
    sub = d.setdefault(name, {})
    if not isinstance(sub, dict):
        raise ValueError(f"{what}{name}: {type(sub).__name__} is not an object of fields")
    return sub


def resolve_train_config(
    config_file: str | None, flags: dict, model_options: tuple[str, ...] = (), pretrained: str | None = None
) -> TrainConfig:
    """Config file (a packaged name or a JSON / TOML path) first, then every flag that was given on top of it.

    A --max-steps flag replaces the file's epochs and an --epochs flag its max_steps; several --shards make a list.
    """
    d = _load_config_file(config_file) if config_file else {}
    if flags.get("max_steps") is not None:
        d.pop("epochs", None)
    if flags.get("epochs") is not None:
        d.pop("max_steps", None)
    if isinstance(flags.get("shards"), (tuple, list)):
        shards = list(flags["shards"])
        flags = {**flags, "shards": (shards[0] if len(shards) == 1 else shards) if shards else None}
    for flag, value in flags.items():
        if value is None:
            continue
        *section, name = _FLAG_FIELDS[flag].split(".")
        (_section(d, section[0]) if section else d)[name] = value
    for text in model_options:
        key, value = _parse_override(text)
        _section(_section(d, "model"), "overrides", "config model.")[key] = value
    if pretrained:
        _section(_section(d, "model"), "overrides", "config model.")["swin_pretrained_file"] = pretrained
    cfg = config_from_dict(d)
    missing = [n for n, v in (("--shards", cfg.data.shards), ("--out", cfg.out)) if not v]
    if missing:
        raise click.UsageError(f"missing {' and '.join(missing)} (give them as flags or in --config)")
    return cfg


def _setup_logging(quiet: bool, verbose: int = 0) -> None:
    """Warnings and errors by default (as occflow-data), INFO with -v, DEBUG with -vv, errors only with -q."""
    level = logging.ERROR if quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger().setLevel(level)


MODEL_EXTRA = "pip install 'occflow[model]'"


def require_model_extra(tool: str) -> None:
    """Exit 1 with what to install when torch or timm is missing (a data-only install of occflow), before the
    model layers' imports would fail as an internal error."""
    missing = [m for m in ("torch", "timm") if importlib.util.find_spec(m) is None]
    if missing:
        raise ToolError(f"{tool} needs {' and '.join(missing)}, which this environment lacks (occflow's data "
                        f"toolkit alone is installed): {MODEL_EXTRA}, or in a checkout pip install -e '.[model]' "
                        "(CPU-only machines: README, Install)", EXIT_BAD_INPUT)


def show_progress(quiet: bool) -> bool:
    """Progress bars on a terminal only (as occflow-data's): never into a log file, a pipe or a batch job's output."""
    return not quiet and sys.stderr.isatty()


_QUIET_HELP = "No progress bars; log only errors (results still print)."
_VERBOSE_HELP = "Log INFO messages (-vv: DEBUG); the default is warnings and errors."


@click.command("train", cls=HopeCommand, context_settings={"help_option_names": ["-h", "--help"]})
@train_flag_options
@click.option("--pretrained", type=click.Path(exists=True, dir_okay=False),
              help="SwinV2-T ImageNet-1K checkpoint file (timm/swinv2_tiny_window16_256.ms_in1k model.safetensors); "
                   "nothing is downloaded.")
@click.option("--config", "config_file", metavar="NAME|FILE",
              help="A packaged config (paper-hope-swin, paper-hope-3d, table2-1-baseline ... table2-9-tta) or a "
                   "JSON / .toml file with TrainConfig sections; flags override it.")
@click.option("--model-option", "model_options", multiple=True, metavar="KEY=VALUE",
              help="HopeConfig override, VALUE as JSON (repeatable), e.g. --model-option latent=false.")
@click.option("-q", "--quiet", is_flag=True, help=_QUIET_HELP)
@click.option("-v", "--verbose", count=True, help=_VERBOSE_HELP)
@debug_option
def train_main(config_file, model_options, pretrained, quiet, verbose, **flags) -> None:
    """Train a HOPE model on rasterized shards.

    \b
    Examples:
      hope-train --shards ds --variant swin --preset tiny --max-steps 20 --out runs/tiny
      hope-train --config paper-hope-swin --shards train --shards val --val-shards heldout \\
          --pretrained swinv2_tiny_window16_256.safetensors --out runs/swin
      hope-train --shards ds --val-shards val --max-steps 5000 --eval-every 500 --swa-epochs 1 --out runs/a
      hope-train --config runs/a/config.json --resume --out runs/a
      torchrun --nproc_per_node=2 -m hope_model.cli train --shards ds --max-steps 100 --out runs/ddp
    """
    require_model_extra("hope-train")
    from .training.distributed import end_distributed
    from .training.train import train

    from occflow_data.errors import NoGroundTruthError

    from .training.preflight import preflight_train

    _setup_logging(quiet, verbose)
    cfg = resolve_train_config(config_file, flags, model_options, pretrained)
    if not show_progress(quiet):
        cfg.progress = False
    preflight_train(cfg)  # every value, weight file and the run directory, before any work
    try:
        result = train(cfg)
    except NoGroundTruthError as e:
        raise click.ClickException(str(e)) from None
    finally:
        end_distributed()
    if result.best is not None:
        click.echo(f"best {result.best['metric']} = {result.best['score']:.4f} at step {result.best['step']}", err=True)
    click.echo(str(result.last_checkpoint))


@click.command("predict", cls=HopeCommand, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--checkpoint", "checkpoints", multiple=True, required=True,
              help="Checkpoint file, a local path (repeat for an ensemble).")
@click.option("--shards", required=True,
              help="Rasterized test dataset directory, or its prefix URL (s3://, gs://, any fsspec URL).")
@click.option("--out", required=True, help="Directory or prefix URL for occupancy_flow_submission.binproto-SSSSS-of-"
              "NNNNN files, each written whole (an earlier run's files of exactly such names are replaced; any other "
              "file or object is left alone).")
@click.option("--tta", is_flag=True, help="Test-time augmentation: rotate by pi, average the flow with weight 0.25.")
@click.option("--scenario-ids", "scenario_ids_file", type=click.Path(exists=True, dir_okay=False),
              help="testing_scenario_ids.txt, a local file (one id a line): exactly these scenarios are predicted, "
                   "each once; a listed id missing from --shards stops the run. Needs --account-name, --authors, "
                   "--affiliation and --method-link.")
@click.option("--allow-missing-ids", is_flag=True,
              help="With --scenario-ids: write a partial submission when listed ids are not in --shards (debugging).")
@click.option(
    "--archive", help="Upload archive to write (.tar.gz of the submission files), a path or a URL "
                      "[default: OUT/submission.tar.gz]."
)
@click.option("--weights", help="Ensemble weights, one per checkpoint, e.g. 0.6,0.4 (normalized).")
@click.option("--device", default="auto", show_default=True, help="auto, cpu, cuda or cuda:N.")
@click.option("--batch-size", default=2, show_default=True, type=int, help="Scenarios per forward pass.")
@click.option("--num-workers", default=0, show_default=True, type=int,
              help="DataLoader worker processes decoding the shards (0: in this process).")
@click.option("--num-shards", type=int, help="Submission files to write [default: one per dataset shard].")
@click.option("--render", "render_dir",
              help="Also draw pictures in this local directory: truth | prediction | overlay per waypoint (PNG), "
                   "a GIF of the 8, and the overlay filmstrip.")
@click.option("--render-limit", default=4, show_default=True, type=int, help="Scenarios to draw.")
@click.option("--amp", is_flag=True, help="bf16 autocast on GPU.")
@click.option("--account-name", help="ChallengeSubmission.account_name (registered e-mail) [default: unset].")
@click.option("--method-name", help="ChallengeSubmission.unique_method_name [default: from the models].")
@click.option("--authors", help="Comma-separated author names [default: unset].")
@click.option("--affiliation", help="ChallengeSubmission.affiliation (your lab or company) [default: unset].")
@click.option("--method-link", help="URL describing the method [default: unset].")
@click.option("--description", help="ChallengeSubmission.description of the method [default: from the models].")
@click.option("-q", "--quiet", is_flag=True, help=_QUIET_HELP)
@click.option("-v", "--verbose", count=True, help=_VERBOSE_HELP)
@debug_option
def predict_main(checkpoints, weights, account_name, method_name, authors, affiliation, method_link, description,
                 quiet, verbose, **opts) -> None:
    """Write challenge submission files for rasterized shards from one checkpoint or an ensemble, and the
    upload archive (a .tar.gz of them); prints the archive's path, size and scenario count.

    \b
    Examples:
      hope-predict --checkpoint runs/a/last.pt --shards test --out sub
      hope-predict --checkpoint runs/swin/swa.pt --checkpoint runs/3d/swa.pt --weights 0.6,0.4 --tta \\
          --shards test --scenario-ids testing_scenario_ids.txt --out sub --device cuda \\
          --account-name me@example.com --authors "A. Author,B. Author" --affiliation Lab \\
          --method-link https://example.com/hope
      hope-predict --checkpoint runs/a/last.pt --shards val --out sub --render pictures
      hope-predict --checkpoint runs/a/last.pt --shards s3://my-bucket/womd/test --out s3://my-bucket/sub
      occflow-data evaluate --shards val --predictions sub/ --json
    """
    require_model_extra("hope-predict")
    from occflow_data.errors import OccflowError

    from .inference.ensemble import parse_weights
    from .inference.predict import PredictConfig, missing_upload_fields, predict

    _setup_logging(quiet, verbose)
    submission = {"account_name": account_name, "affiliation": affiliation, "method_link": method_link,
                  "description": description, "unique_method_name": method_name}
    if authors:
        submission["authors"] = tuple(a.strip() for a in authors.split(",") if a.strip())
    if opts.get("scenario_ids_file") and (missing := missing_upload_fields(submission)):
        raise click.UsageError(f"a leaderboard submission (--scenario-ids) needs {', '.join(missing)}: the "
                               "challenge reads them from every submission file")
    try:
        w = parse_weights(weights)
    except ValueError as e:
        raise click.BadParameter(str(e), param_hint="--weights") from None
    cfg = PredictConfig(
        checkpoints=tuple(checkpoints),
        weights=None if w is None else tuple(w),
        progress=show_progress(quiet),
        submission=submission,
        **opts,
    )
    try:
        result = predict(cfg)
    except OccflowError as e:  # a bad id list, a scenario held twice, a grid mismatch: one line, nothing written
        raise click.ClickException(str(e)) from None
    click.echo(result.summary())


@click.group(cls=HopeGroup, context_settings={"help_option_names": ["-h", "--help"]})
@debug_option
def main() -> None:
    """HOPE training and prediction (the same commands as hope-train and hope-predict)."""


main.add_command(train_main)
main.add_command(predict_main)

if __name__ == "__main__":
    sys.exit(main())
