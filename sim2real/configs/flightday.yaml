# A flight day as the paper flew it: one runner and two chasers (Tello EDU on the lab's Wi-Fi), a VRPN motion
# capture system (Y up), the flight-geometry scenario in the 8 x 7 x 4 m room. `pb-pursuit fly --twin` flies
# the same file against the simulator (the addresses and the mocap are the twin's then).
drones:
  runner:   {ip: 192.168.10.11, body: runner,   home: [1.0, 1.3]}
  chaser_0: {ip: 192.168.10.12, body: chaser_0, home: [0.0, 2.5]}
  chaser_1: {ip: 192.168.10.13, body: chaser_1, home: [0.0, 0.1]}
target_body: null           # the box's rigid body name; null: the scenario's box position
mocap:
  system: vrpn              # optitrack, vrpn, vicon, qualisys, mock; stream: a `pb-pursuit twin` elsewhere
  params: {hostname: 192.168.10.2}
  up_axis: y                # the system's up axis; poses are turned Z up
  stale_s: 0.1              # a body older than this is lost
link:
  rc_full_scale: 2.0        # m/s at full stick (the paper: 1 m/s was half stick)
  yaw_full_scale: 1.75      # rad/s at full stick
  state_port: 8890
  watchdog_s: 0.3           # hover when no velocity comes for this long
  timeout_s: 0.5            # per try of a command (takeoff: 8 s, land: 10 s)
  retries: 5                # tries of a command on a lossy link
rate_hz: 50                 # the policy loop
angle: null                 # the chasers' line [deg]: one of 60, 40, 30, 22.5, 15, 10, or null to draw
point: null                 # index of the chasers' distance along it (1.5, 1.75, 2.0, 2.25 m), or null
min_battery: 30             # % at preflight
geofence_margin: 0.3        # m inside the room's walls, floor and ceiling
max_episode_s: 30
start_tolerance: 0.15       # m: close enough to a start pose
start_timeout_s: 20
approach_speed: 0.5         # m/s on the way to the starts
lost_abort_s: 1.0           # ... and the episode ends after this long
silent_s: 1.5               # a drone whose state stops for this long ends the episode
log_dir: runs/flightday
