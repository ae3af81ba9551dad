"""``furuta-rt config show``: the merged config of a file and ``--set``."""

from __future__ import annotations

from typing import Any, List, Optional

import click
import yaml

from furuta_rt import config as cfgmod
from furuta_rt.cli.common import config_option, load, set_option


@click.group(name="config")
def config_group() -> None:
    """Configs: show what a file and --set amount to."""


@config_group.command(name="show")
@config_option
@set_option
@click.argument("key", required=False, metavar="[KEY.PATH]")
def show(config_path: str, sets: List[str], key: Optional[str]) -> None:
    """Print the merged config (defaults, the file, then --set) as YAML.

    Only the schema is checked here; `furuta-rt check` checks the rest."""
    cfg = load(config_path, sets, full=False)
    value: Any = cfg.to_dict()
    if key:
        try:
            cfgmod.schema_node(key)
        except cfgmod.ConfigError as e:
            raise click.UsageError(str(e)) from None
        value = cfgmod.get_path(cfg, key)
    text = yaml.safe_dump(value, sort_keys=False, default_flow_style=None)
    click.echo(text.rstrip("\n").removesuffix("\n..."))
