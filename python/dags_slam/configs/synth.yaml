# dags-slam synth: defaults of the synthetic dynamic RGB-D benchmark (python/dags_slam/synth).
# The generator carries the same values in SynthConfig (tests/synth checks the two agree);
# override any of them with `dags-slam synth --set KEY=VALUE` or generate(..., KEY=VALUE).
# Presets (PRESETS in dags_slam/synth/config.py) change trajectory, actors and sensor effects.

# --- camera ---------------------------------------------------------------------------------
fx: 535.4            # TUM fr3 colour intrinsics at 640x480 (TUM dataset page); scaled with --size
fy: 539.2            # TUM fr3
cx: 320.1            # TUM fr3 (pixel centres at integer coordinates, SPEC Conventions)
cy: 247.6            # TUM fr3
depth_scale: 5000.0  # SPEC File formats: uint16 depth PNG = metres x 5000
fps: 30.0            # issue 3: trajectories resampled to 30 Hz (TUM's frame rate)

# --- trajectory and room -----------------------------------------------------------------------
trajectory: walking_xyz  # TUM fr3 sequence whose ground truth drives the camera (preset sets it)
camera_height: 1.35      # proposed: mean camera height above the floor (hand-held, TUM-like)

# --- actors ------------------------------------------------------------------------------------
people: 2              # proposed: articulated walkers (TUM fr3 walking has two people)
sitting: true          # proposed: walkers sit on the desk's chairs now and then
walk_speed: 1.0        # proposed: m/s at full gait (indoor walking 0.8-1.3 m/s)
person_tracking: false # preset person_tracking: one person kept 1.15 m ahead of the camera
balloon: false         # preset balloon: a drifting balloon, COCO class -1 (BONN balloon-like)
carried_box: false     # preset moving_box: a walker carries a box, class -1 (BONN moving_box)
cutouts: false         # preset people_photo: real RGBA person photos on cards
posters: false         # preset people_posters: the person photos hung static on the front wall
lateral_walker: false  # preset people_posters: the first walker (or walking photo) paces sideways

# --- shading -----------------------------------------------------------------------------------
ambient: 0.45          # proposed: Lambertian ambient term
diffuse: 0.55          # proposed: Lambertian point-light term (light under the ceiling)

# --- depth model (Kinect v1) -------------------------------------------------------------------
depth_noise: true      # false: noise-free depth with range limits only
depth_min: 0.4         # Kinect v1 near limit (m)
depth_max: 5.0         # proposed far limit (m); Kinect v1 returns data to ~4-6 m
sigma0: 0.0012         # Nguyen, Izadi, Lovell 2012: sigma_z = 0.0012 + 0.0019 (z - 0.4)^2 (m)
sigma2: 0.0019         # Nguyen et al. 2012 (quadratic term)
baseline_m: 0.075      # Kinect v1 projector-camera baseline (m)
subpixel: 8.0          # Kinect v1 disparity resolution: 1/8 pixel (Khoshelham & Elberink 2012)
projector_shadow: true # holes where a nearer surface blocks the projector (depth-edge shadows)
edge_relative: 0.04    # proposed: a neighbour differing by > 4 % of z marks a depth edge
edge_hole_prob: 0.5    # proposed: drop-out probability at (dilated) depth edges
dark_albedo: 0.03      # proposed: albedo luminance below which the IR pattern is lost
dark_hole_prob: 0.7    # proposed: drop-out probability on dark surfaces
grazing_cos: 0.15      # proposed: |cos incidence| below which surfaces are grazing (~81 deg)
grazing_hole_prob: 0.8 # proposed: drop-out probability on grazing surfaces
dropout_prob: 0.002    # proposed: sparse random drop-outs

# --- colour model ------------------------------------------------------------------------------
rgb_noise_sigma: 2.0     # proposed: Gaussian read noise, grey levels
exposure_changes: false  # presets walking_halfsphere, crowd: slow global gain drift
exposure_amplitude: 0.25 # proposed: +-25 % gain
exposure_period_s: 7.0   # proposed: period of the gain drift (s)
motion_blur: false       # presets walking_rpy, walking_halfsphere: blur along image motion
exposure_time_s: 0.02    # proposed: exposure time for motion blur (s)
blur_taps: 5             # proposed: samples along the motion segment
pixel_samples: 1         # colour rays per pixel and axis (box filter; 1 = centre ray)

# --- ground truth and output -------------------------------------------------------------------
dynamic_speed: 0.01    # SPEC: dynamic/ marks surfaces moving faster than 1 cm/s
velocity_dt: 0.005     # proposed: central-difference step for surface velocity (s)
cloud_spacing: 0.01    # SPEC: static_cloud.ply spacing <= 1 cm
cloud_views: 40        # proposed: frames whose visibility selects static_cloud.ply points
png_compression: 1     # proposed: zlib level of the PNGs (1 = fast, ~TUM-sized files)
