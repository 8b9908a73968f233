"""What the engine benchmarks share (they run as scripts: ``python bench/X.py`` puts
this folder on the import path)."""

from granjet import config


def short(cfg: config.Config, transient: float, average: float) -> config.Config:
    """``cfg`` cut to ``transient`` + ``average`` D_tar/U0: one checkpoint at the end, two
    blocks of one frame each, so any short window is a valid config."""
    return cfg.replace(**{
        "time.transient": transient, "time.average": average,
        "output.checkpoint_interval": transient + average,
        "analysis.blocks": 2, "output.dump_interval": average / 2})
