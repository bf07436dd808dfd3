"""Command-line pieces the analysis tools share: choosing a model and a gait."""
import argparse
import re
import sys

from ..config import load_parameters, model_from_parameters
from ..gaits.library import get_gait, get_spec
from ..mechanics import PARAMETERS


def accept_negative_numbers(parser):
    """Let option values be any negative float literal (``--goal -1e-3 0 -inf``): argparse (3.11) takes
    only ``-1`` and ``-1.5`` for numbers and anything else after a dash for an option, which would
    refuse ``-1e-3`` as a missing argument. Returns ``parser``."""
    parser._negative_number_matcher = re.compile(r'^-(\d|\.\d|inf|nan)', re.IGNORECASE)
    return parser


def add_model_arguments(parser):
    """--system, repeatable --param NAME=VALUE and --config."""
    parser.add_argument('--system', choices=sorted(PARAMETERS),
                        help='model: vis (variable inertia) or os (original snakeboard); '
                             'default: robot.yaml `system`')
    parser.add_argument('--param', action='append', default=[], metavar='NAME=VALUE',
                        help='a physical parameter (vis: ' + ', '.join(PARAMETERS['vis']) + '; os: '
                             + ', '.join(PARAMETERS['os']) + '); unnamed ones come from --config')
    parser.add_argument('--config', help='robot.yaml to take the parameters from (default: the '
                                         "package's config/robot.yaml)")
    parser.add_argument('--stated-params', action='store_true',
                        help='with --gait: start from the parameters the gait is stated for (the '
                             "paper's m = R = H = 1, ...) instead of robot.yaml")


def add_gait_arguments(parser, required=True):
    """--gait NAME, or --phi1 EXPR --phi2 EXPR with --period."""
    group = parser.add_argument_group('gait (a named gait, or two expressions in t)')
    group.add_argument('--gait', help='a named gait (list them with list_gaits)')
    group.add_argument('--phi1', metavar='EXPR', help='phi1(t) in rad, e.g. "pi/4*sin(t)"')
    group.add_argument('--phi2', metavar='EXPR', help='phi2(t) in rad')
    group.add_argument('--period', type=float,
                       help='period of --phi1/--phi2 in s (default 2*pi); with --gait, rescales time')
    parser.set_defaults(_gait_required=required)


def _parameter(text):
    name, sep, value = text.partition('=')
    if not sep:
        raise ValueError(f'--param {text!r}: expected NAME=VALUE')
    try:
        return name.strip(), float(value)
    except ValueError:
        raise ValueError(f'--param {text!r}: {value!r} is not a number') from None


def model_from_arguments(args):
    """The model named by --system/--param/--config/--stated-params. Without --system a named gait
    runs on its own system (an OS gait on the OS)."""
    spec = get_spec(args.gait) if getattr(args, 'gait', None) else None
    system = args.system or (spec.system if spec else None)
    if args.stated_params:
        if spec is None:
            raise ValueError('--stated-params needs --gait')
        params = {'system': spec.system, **spec.params}
    else:
        params = load_parameters(args.config)
    return model_from_parameters(params, system=system, **dict(map(_parameter, args.param)))


def gait_from_arguments(args):
    """The gait named by --gait or built from --phi1/--phi2; None if none was given and none is
    required."""
    if args.gait and (args.phi1 or args.phi2):
        raise ValueError('give either --gait or --phi1/--phi2, not both')
    if args.gait:
        gait = get_gait(args.gait)
        return gait if args.period is None else gait.with_period(args.period)
    if args.phi1 or args.phi2:
        if not (args.phi1 and args.phi2):
            raise ValueError('--phi1 and --phi2 go together')
        from ..gaits.expression import ExpressionGait  # sympy: only for expressions
        return ExpressionGait(args.phi1, args.phi2, period=args.period or 2 * 3.141592653589793)
    if args._gait_required:
        raise ValueError('a gait is needed: --gait NAME or --phi1 EXPR --phi2 EXPR')
    return None


def run(main):
    """Run ``main()``; a ValueError is a usage error: its message and exit status 2, no traceback."""
    try:
        return main()
    except ValueError as err:
        print(f'error: {err}', file=sys.stderr)
        raise SystemExit(2) from None


class Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """--help with defaults and the module docstring's line breaks kept."""
