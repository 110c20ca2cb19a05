"""``physguide export``: a recorded run as BVH and robot CSV."""

from __future__ import annotations

from .common import error


def cmd_export(args) -> int:
    from physguide_physics.humanoid import HumanoidError, build_humanoid
    from physguide_physics.mocap.clip import MocapError
    from physguide_physics.robot.mapping import RobotRetargetError

    from ..bagio import BagError
    from ..export import ExportError, choose_body, export_run
    args.bag = args.bag or args.bag_option
    if not args.bag:
        return error('physguide export', 'give the recorded run: physguide export <bag> --bvh ...', 2)
    if not args.bvh and not args.robot_csv:
        return error('physguide export', 'give --bvh and/or --robot-csv', 2)
    try:
        dims = choose_body(args.bag, args.body, args.height)
        lines = export_run(args.bag, build_humanoid(dims), bvh=args.bvh, robot_csv=args.robot_csv,
                           robot=args.robot, model=args.robot_model, retarget=args.retarget)
    except (ExportError, BagError, MocapError, RobotRetargetError, HumanoidError, OSError) as err:
        return error('physguide export', str(err))
    for line in lines:
        print(line)
    return 0


def add_arguments(sub) -> None:
    """Register the export command(s) on the ``physguide`` subparsers."""
    ex = sub.add_parser('export', help='a recorded run as BVH (simulated human) and CSV (robot joint angles)',
                        description='Read a recorded run (a bag with the physics_tracker\'s /joint_states, '
                                    '/root_pose and /contacts, and /robot/joint_states when the robot_retargeter '
                                    'ran) and write the simulated human motion as BVH (Y up, cm, our skeleton) '
                                    'and the robot motion as CSV (time, stamp_ns, base pose, one column per '
                                    'joint in rad): recorded robot commands when the bag has them, else the '
                                    'human motion retargeted onto --robot.')
    ex.add_argument('bag', nargs='?', help='recorded run (bag directory)')
    ex.add_argument('--bag', dest='bag_option', metavar='BAG', help='the same as the positional bag (older form)')
    ex.add_argument('--bvh', help='BVH file to write')
    ex.add_argument('--robot-csv', help='CSV file of robot joint angles to write')
    ex.add_argument('--robot', default='g1', help='robot for --robot-csv when retargeting (g1, h1 or a mapping YAML)')
    ex.add_argument('--robot-model', help='robot MJCF (default: the mapping\'s, in the data folder)')
    ex.add_argument('--retarget', action='store_true', help='retarget even when the bag has /robot/joint_states')
    ex.add_argument('--body', help='human body JSON (bodies/<id>.json) the run used (default: the body recorded '
                    'in the bag, /body; a different one is refused)')
    ex.add_argument('--height', type=float, help='the run used the standard body of this height (m); for bags '
                    'without /body')
    ex.set_defaults(func=cmd_export)
