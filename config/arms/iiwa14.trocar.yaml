# Side file of iiwa14.urdf for trocar (docs/arm_models.md "URDF arms"): which chain is the arm.
# Link radii and the tool radius come from the URDF's collision cylinders.
name: iiwa14
base_link: iiwa_link0
tip_link: iiwa_tool_tip
