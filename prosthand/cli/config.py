"""``prosthand config --dump``: the configuration ``prosthand simulate`` runs, as TOML with every key.

``prosthand config --dump`` prints the defaults (the paper's scenario), one comment per key;
``prosthand config --dump --config FILE.toml`` prints FILE's configuration with every default
filled in. Either output, saved, is a configuration file that ``prosthand simulate --config``
reads back into the same configuration.
"""

from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    p = sub.add_parser("config", help="print the simulation's configuration as TOML (--dump)", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dump", action="store_true", help="print every key with its value and a comment")
    p.add_argument("--config", metavar="FILE.toml", default=None,
                   help="the configuration to print (default: the defaults)")
    p.set_defaults(func=run, parser=p)


def run(args: argparse.Namespace) -> int:
    """Print the configuration as TOML; returns the exit status (0).

    Raises:
        ConfigError: ``--config`` names a file that is not a valid configuration.
    """
    from ..config import load_config, to_toml

    if not args.dump:
        args.parser.error("nothing to do: give --dump (prosthand config --dump > my.toml)")
    print(to_toml(load_config(args.config)), end="")
    return 0
