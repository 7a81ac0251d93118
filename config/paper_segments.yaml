# Body segment parameters of the paper (Consiglieri & Pires, Tables 1 and 2; McConville et
# al. 1980), 70 kg / 1.70 m subject. m5, m6 are BOTH upper arms / BOTH forearm-hands.
# com: distance r_i of the centre of mass from the distal end (m), as in equation (2).
# Table 1's "I_i (kg m)" row is in kg m^2.
name: consiglieri_pires_2009
gravity: 9.81
foot_angle: 0.0   # alpha (rad): not given in the paper; theta_ankle = q1 - alpha
segments:
  shank:        {mass: 7.5,  com: 0.274, length: 0.435, inertia: 0.065}
  thigh:        {mass: 15.2, com: 0.251, length: 0.4,   inertia: 0.126}
  pelvis:       {mass: 10.5, com: 0.1,   length: 0.2,   inertia: 0.08}
  head_trunk:   {mass: 31.3, com: 0.143, length: 0.475, inertia: 1.39}
  upper_arm:    {mass: 3.5,  com: 0.15,  length: 0.33,  inertia_x: 0.01,  inertia_z: 0.01}
  forearm_hand: {mass: 2.3,  com: 0.12,  length: 0.27,  inertia_x: 0.006, inertia_z: 0.006}
