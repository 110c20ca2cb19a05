"""``physguide bag play | record | info | from-video``: rosbag2 bags without a ROS install."""

from __future__ import annotations

from .common import add_group, error


def cmd_bag_info(args) -> int:
    from ..bagio import BagError, bag_info
    try:
        print(bag_info(args.bag).format())
    except BagError as err:
        return error('physguide bag info', str(err))
    return 0


def cmd_bag_play(args) -> int:
    from rclpy.parameter import Parameter

    from physguide_physics.node_runtime import run_node
    from ..nodes.bag_player import BagPlayerNode
    params = {
        'bag': str(args.bag), 'rate': float(args.rate), 'loop': bool(args.loop),
        'start_offset': float(args.start_offset), 'publish_clock': not args.no_clock,
        'wait_for_subscribers': bool(args.wait_for_subscribers),
        'start_delay': float(args.start_delay),
    }
    if args.topics:
        params['topics'] = list(args.topics)
    return run_node(BagPlayerNode, label='physguide bag play: error',
                          parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def cmd_bag_record(args) -> int:
    from rclpy.parameter import Parameter

    from physguide_physics.node_runtime import run_node
    from ..nodes.bag_recorder import BagRecorderNode
    params = {'output': str(args.output), 'topics': list(args.topics),
              'storage': 'sqlite3' if args.sqlite3 else args.storage,
              'max_messages': int(args.max_messages)}
    return run_node(BagRecorderNode, label='physguide bag record: error',
                          parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def cmd_bag_from_video(args) -> int:
    from ..bagio import BagError
    from ..videobag import VideoBagError, VideoBagInterrupted, load_camera_yaml, write_video_bag
    prog = 'physguide bag from-video'
    try:
        camera = load_camera_yaml(args.camera_info) if args.camera_info else None
        s = write_video_bag(args.video, args.output, fps=args.fps, camera=camera, fov_deg=args.fov,
                            keypoints=args.keypoints, max_frames=args.max_frames, storage=args.storage,
                            frame_id=args.frame_id, start_s=args.start, progress=not args.no_progress)
    except VideoBagInterrupted as err:
        return error(prog, str(err), err.exit_code)
    except (VideoBagError, BagError) as err:
        return error(prog, str(err))
    except Exception as err:  # noqa: BLE001 - the detector or the video library failing: one line
        return error(prog, f'{type(err).__name__}: {err}')
    topics = '/image, /camera_info' + (f', /keypoints ({s["with_person"]} with a person)' if s['keypoints'] else '')
    print(f'wrote {s["out"]}: {s["frames"]} frames of {s["width"]}x{s["height"]} over {s["duration_s"]:.3f} s '
          f'({s["fps"]:.2f} fps), fx {s["fx"]:.1f} px; topics {topics}')
    return 0


def add_arguments(sub) -> None:
    """Register the bag command(s) on the ``physguide`` subparsers."""
    bsub = add_group(sub, 'bag', 'play, record and inspect rosbag2 bags',
                  'rosbag2 bags (MCAP or sqlite3) without a ROS install.', '<bag command>')

    play = bsub.add_parser('play', help='publish a bag with its original stamps and /clock',
                           description='Publish every message of a bag as recorded (original bytes and '
                                       'stamps), paced by its recording times, and publish /clock.')
    play.add_argument('bag', help='bag directory')
    play.add_argument('--rate', '-r', type=float, default=1.0, help='speed factor (default 1.0)')
    play.add_argument('--loop', '-l', action='store_true', help='play again from the start at the end')
    play.add_argument('--start-offset', type=float, default=0.0, metavar='SECONDS',
                      help='skip this many seconds from the start of the bag')
    play.add_argument('--topics', nargs='+', help='play only these topics')
    play.add_argument('--no-clock', action='store_true', help='do not publish /clock')
    play.add_argument('--wait-for-subscribers', action='store_true',
                      help='wait (up to 10 s) until every topic has a subscriber before playing')
    play.add_argument('--start-delay', type=float, default=0.0, metavar='SECONDS',
                      help='wait this long before playing')
    play.set_defaults(func=cmd_bag_play)

    rec = bsub.add_parser('record', help='record topics to a new bag (MCAP by default)',
                          description='Record topics until Ctrl-C (or --max-messages). Topics are '
                                      'subscribed when their publishers appear.')
    rec.add_argument('topics', nargs='+', help='topics to record')
    rec.add_argument('--output', '-o', required=True, help='bag directory to create')
    rec.add_argument('--storage', '-s', choices=('mcap', 'sqlite3'), default='mcap',
                     help='storage format (default mcap)')
    rec.add_argument('--sqlite3', action='store_true', help='same as --storage sqlite3')
    rec.add_argument('--max-messages', type=int, default=0,
                     help='stop after this many messages in total (default: no limit)')
    rec.set_defaults(func=cmd_bag_record)

    info = bsub.add_parser('info', help='summarise a bag; checks that every message is readable',
                           description='Print storage, duration, message counts and types per topic. '
                                       'Exit 1 with a clear message for a missing, truncated or corrupt bag.')
    info.add_argument('bag', help='bag directory')
    info.set_defaults(func=cmd_bag_info)

    fv = bsub.add_parser('from-video', help='a video file as a bag of image and camera_info (and keypoints)',
                         description='Decode a video with OpenCV and write every frame as /image '
                                     '(sensor_msgs/Image, rgb8) and /camera_info (sensor_msgs/CameraInfo), and with '
                                     '--keypoints also /keypoints (physguide_msgs/Keypoints2D, COCO-17, from the '
                                     'keypoint_detector\'s MediaPipe model; empty when nobody is seen). Stamps are '
                                     'the video\'s frame times from --start (the first frame at --start); where the '
                                     'file has none, frame index / frame rate. Exit 1 with one line for a missing '
                                     'or unreadable video or a bad camera yaml.',
                         epilog='An uncompressed 640x480 rgb8 frame takes 0.9 MB in the bag: 30 s at 30 fps is '
                                'about 830 MB; use --max-frames for a short sample.')
    fv.add_argument('video', help='video file (anything OpenCV\'s FFmpeg reads: mp4, avi, mkv, mov, ...)')
    fv.add_argument('--output', '-o', required=True, help='bag directory to create')
    fv.add_argument('--fps', type=float, help='frame rate to stamp with (frame k at k / FPS); overrides the '
                    'file\'s frame times and rate, for files whose rate is missing or wrong')
    cam = fv.add_mutually_exclusive_group()
    cam.add_argument('--camera-info', metavar='YAML', help='ROS camera_info YAML for the video\'s resolution '
                     '(image_width, image_height, camera_matrix, distortion_model, distortion_coefficients, '
                     'rectification_matrix, projection_matrix), as camera_calibration writes it')
    cam.add_argument('--fov', type=float, default=60.0, metavar='DEG',
                     help='without --camera-info: a pinhole with this horizontal field of view, principal point '
                          'at the centre, no distortion (default 60)')
    fv.add_argument('--keypoints', action='store_true', help='also write /keypoints from the detector '
                    '(MediaPipe Pose in video mode, about 30 ms per 640x480 frame on one core)')
    fv.add_argument('--max-frames', type=int, default=0, metavar='N', help='stop after N frames (default: all)')
    fv.add_argument('--storage', '-s', choices=('mcap', 'sqlite3'), default='mcap', help='default mcap')
    fv.add_argument('--start', type=float, default=0.0, metavar='SECONDS',
                    help='stamp of the first frame, in seconds (default 0)')
    fv.add_argument('--frame-id', default='camera_optical', help='header frame_id (default camera_optical)')
    fv.add_argument('--no-progress', action='store_true', help='no progress bar')
    fv.set_defaults(func=cmd_bag_from_video)
