"""Training a custom YOLO detector offline with Ultralytics (:func:`train_yolo`) and exporting it to
ONNX (:func:`export_onnx`); the dataset it trains on comes from :mod:`robosight.detect.datasets`.

Nothing here touches the network: :func:`train_yolo` imports ultralytics lazily, switches its online
features off, and refuses a weights name that is not a local file instead of downloading it.
"""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path
from typing import Any

from robosight.detect.base import set_ultralytics_offline_env
from robosight.errors import (
    InputError,
    MissingDependencyError,
    RobosightError,
    require_int,
)

__all__ = ["export_onnx", "train_yolo"]


# --------------------------------------------------------------------------------------------------
# Offline ultralytics training
# --------------------------------------------------------------------------------------------------


def _import_ultralytics(purpose: str) -> Any:
    """``ultralytics``, imported with robosight's offline settings (:func:`set_ultralytics_offline_env`);
    :class:`MissingDependencyError` naming ``purpose`` when it is not installed."""
    set_ultralytics_offline_env()
    try:
        import ultralytics
    except ImportError as exc:
        raise MissingDependencyError(package="ultralytics", extra="ultralytics", purpose=purpose) from exc
    return ultralytics


def _local_font(font_path: str | Path | None) -> Path | None:
    """A TrueType font on this machine: ``font_path``, matplotlib's DejaVu Sans, or a system font."""
    if font_path is not None:
        p = Path(font_path)
        if not p.is_file():
            raise InputError(f"font_path not found: {p}")
        return p
    spec = importlib.util.find_spec("matplotlib")  # no import: only its bundled font file is wanted
    if spec is not None and spec.origin is not None:
        p = Path(spec.origin).parent / "mpl-data" / "fonts" / "ttf" / "DejaVuSans.ttf"
        if p.is_file():
            return p
    for root in (Path("/usr/share/fonts"), Path("/usr/local/share/fonts"), Path("C:/Windows/Fonts")):
        if root.is_dir():
            fonts = sorted(root.rglob("*.ttf"), key=lambda f: (f.name != "DejaVuSans.ttf", str(f)))
            if fonts:
                return fonts[0]
    return None


def _check_model(model: str | Path) -> str:
    text = str(model)
    suffix = Path(text).suffix.lower()
    if "://" in text:
        raise InputError(f"model must be a local file or an architecture .yaml name, not a URL: {text}")
    if suffix == ".pt":
        p = Path(text).expanduser()
        if not p.is_file():
            raise InputError(
                f"weights file not found: {p} (robosight never downloads weights; put the .pt file there, "
                "or train from scratch with an architecture such as 'yolo11n.yaml')"
            )
        return str(p.resolve())
    if suffix in (".yaml", ".yml"):
        p = Path(text).expanduser()
        if p.is_file():
            return str(p.resolve())
        if len(p.parts) > 1:
            raise InputError(f"model architecture file not found: {p}")
        return text  # a name shipped inside ultralytics (yolo11n.yaml), resolved there
    raise InputError(f"model must be a local .pt weights file or an architecture .yaml, got {text!r}")


def train_yolo(
    data_yaml: str | Path,
    model: str | Path = "yolo11n.yaml",
    *,
    epochs: int = 100,
    imgsz: int = 640,
    batch: int = 16,
    device: str = "cpu",
    workers: int = 0,
    project: str | Path | None = None,
    name: str = "train",
    font_path: str | Path | None = None,
    seed: int = 0,
    plots: bool = False,
    amp: bool = False,
    exist_ok: bool = False,
    **overrides: Any,
) -> Path:
    """Train an Ultralytics YOLO detector on ``data_yaml`` offline; return the path of ``best.pt``.

    ``model`` is a local ``.pt`` file (fine-tuning; a ``.pt`` that does not exist is an
    :class:`InputError`, never a download) or an architecture ``.yaml`` — a local file or a name
    ultralytics ships, such as ``yolo11n.yaml`` (from scratch). Runs go to ``project/name`` (``project``
    defaults to ``runs`` beside ``data_yaml``; an existing ``name`` gets a number appended unless
    ``exist_ok``). ``overrides`` are passed to ``ultralytics.YOLO.train`` as they are (``patience``,
    ``lr0``, ...).

    Offline measures, applied before ultralytics is imported (defaults only: variables already set win,
    and an ultralytics imported earlier in the process keeps the settings it read then):
    ``YOLO_OFFLINE=1`` (no connectivity checks, analytics or hub), ``YOLO_AUTOINSTALL=false`` (no pip
    installs) and ``YOLO_CONFIG_DIR`` in the user cache (``$XDG_CACHE_HOME/robosight/ultralytics``).
    Ultralytics checks for ``Arial.ttf`` in its config folder on every dataset check and downloads it when
    missing; a local font (``font_path``, else matplotlib's DejaVu Sans, else a system ``.ttf``) is
    copied there under that name first. ``amp`` is forced off on the CPU; on a GPU ``amp=True`` makes
    ultralytics run its AMP self-check, which wants ``yolo26n.pt`` in its weights folder (offline it is
    skipped with a warning). Third-party loggers that ultralytics enables when their packages are
    installed (wandb, mlflow, ...) follow their own settings.

    Raises :class:`MissingDependencyError` when ultralytics is not installed (``robosight[ultralytics]``),
    :class:`InputError` for a missing ``data_yaml``, a bad model name, bad numbers or no local font, and
    :class:`RobosightError` when training ends without a ``best.pt``.
    """
    data = Path(data_yaml).expanduser()
    if not data.is_file():
        raise InputError(f"data_yaml not found: {data}")
    model_arg = _check_model(model)
    epochs = require_int("epochs", epochs, 1)
    imgsz = require_int("imgsz", imgsz, 32)
    batch = require_int("batch", batch, 1)
    workers = require_int("workers", workers, 0)
    if not isinstance(name, str) or not name or "/" in name or "\\" in name:
        raise InputError(f"name must be a plain folder name, got {name!r}")
    font = _local_font(font_path)
    if font is None:
        raise InputError(
            "no local TrueType font found for ultralytics' plots (it would download Arial.ttf); pass font_path="
        )
    run_root = Path(project).expanduser() if project is not None else data.parent / "runs"
    reserved = {"data", "model", "epochs", "imgsz", "batch", "device", "workers", "project", "name"} & set(overrides)
    if reserved:
        raise InputError(f"pass {sorted(reserved)} as train_yolo's own arguments, not as overrides")

    ultralytics = _import_ultralytics("training a detector")
    from ultralytics.utils import USER_CONFIG_DIR

    config_dir = Path(USER_CONFIG_DIR)
    config_dir.mkdir(parents=True, exist_ok=True)
    for wanted in ("Arial.ttf", "Arial.Unicode.ttf"):
        if not (config_dir / wanted).exists():
            shutil.copyfile(font, config_dir / wanted)

    try:
        yolo = ultralytics.YOLO(model_arg, task="detect")
    except FileNotFoundError as exc:
        raise InputError(f"model {model_arg!r} not found locally or among ultralytics' architectures: {exc}") from None
    on_cpu = str(device).strip().lower() == "cpu"
    yolo.train(
        data=str(data.resolve()),
        epochs=epochs,
        imgsz=imgsz,
        batch=batch,
        device=device,
        workers=workers,
        project=str(run_root.resolve()),
        name=name,
        exist_ok=exist_ok,
        seed=seed,
        plots=plots,
        amp=bool(amp) and not on_cpu,
        **overrides,
    )
    trainer = yolo.trainer
    best = Path(trainer.best) if trainer is not None else None
    if best is None or not best.is_file():
        raise RobosightError(f"ultralytics training finished without writing best.pt (expected {best})")
    return best


def export_onnx(weights: str | Path, imgsz: int = 640, opset: int | None = None) -> Path:
    """Export an Ultralytics ``.pt`` to ONNX (static input ``imgsz``, no simplifier, so nothing needs to
    be installed or downloaded) for :class:`robosight.detect.onnx.OnnxDetector`; returns the ``.onnx``
    path (beside the weights). Needs ``robosight[ultralytics]`` and the ``onnx`` package."""
    path = Path(weights).expanduser()
    if not path.is_file() or path.suffix.lower() != ".pt":
        raise InputError(f"weights not found or not a .pt file: {path}")
    imgsz = require_int("imgsz", imgsz, 32)
    ultralytics = _import_ultralytics("exporting to ONNX")
    kwargs: dict[str, Any] = {"format": "onnx", "imgsz": imgsz, "simplify": False, "dynamic": False}
    if opset is not None:
        kwargs["opset"] = int(opset)
    out = ultralytics.YOLO(str(path)).export(**kwargs)
    return Path(out)
