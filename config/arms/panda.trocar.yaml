# Side file of panda.urdf for trocar (docs/arm_models.md "URDF arms"): which chain is the arm.
# Link radii and the tool radius come from the URDF's collision cylinders.
name: panda
base_link: panda_link0
tip_link: panda_tool_tip
