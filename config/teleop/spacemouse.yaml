# `trocar teleop --device spacemouse` (docs/cli.md, "trocar teleop"): the SpaceMouse's six axes as
# spacenavd reports them (libspnav counts: x right, y up, z toward the user; rx ry rz the twists
# about them; about +-350 at full deflection) to v_u: insertion along the tool axis a_t and the
# rotation rates about a_t, o_t, n_t at the incision. Per component: the device axis (x, y, z, rx,
# ry, rz or 0..5), its sign, a deadband (counts inside it give 0, the output then rises from 0, no
# step) and the output at full deflection. Check the signs on your device with the status line.
full_scale: 350                                      # |counts| at full deflection [counts]
insertion: {axis: y, sign: -1, deadband: 40, scale: 0.005}  # press the cap down: insert [m/s]
about_a:   {axis: ry, sign: 1, deadband: 40, scale: 0.2}    # twist the cap: roll about the tool axis [rad/s]
about_o:   {axis: rx, sign: 1, deadband: 40, scale: 0.2}    # tilt forward/back [rad/s]
about_n:   {axis: rz, sign: 1, deadband: 40, scale: 0.2}    # tilt left/right [rad/s]
# Clamps, at most the rcm_controller's limits (0.05 m/s, 1 rad/s: it rejects faster v_u).
max_insertion_speed: 0.01  # [m/s]
max_angular_rate: 0.3      # [rad/s]
hold_button: 0             # left button: request HOLD, v_u to 0 until the cap is back at rest
rcm_button: 1              # right button: request RCM (the tool at the incision)
# spacenavd sends motion events only while the cap moves: v_u is held this long after the last
# one, then falls linearly to 0 over `decay` (a lost "back at rest" event cannot keep the tool moving).
timeout: 0.25  # [s] raise it if v_u stutters while you hold the cap steady
decay: 0.1     # [s]
