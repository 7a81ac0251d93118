# How `ergorow import-c3d` reads a lab's C3D file (docs/lab.md). Copy and edit for your lab.
# A marker entry is one label or a list of labels (the point is their mean, e.g. both sides
# of the handle). Labels with a subject prefix ("Rower:RKNE") match their plain name.
units: auto            # marker units: auto (the C3D's POINT:UNITS), mm, cm or m
axes:                  # each ergometer axis as a signed axis of the lab (C3D) frame
  x: +X                #   lateral, to the rower's right
  y: +Y                #   towards the flywheel
  z: +Z                #   up
segments:              # sagittal angle of the line from -> to (the model's link vectors)
  shank:     {from: RANK, to: RKNE}              # ankle -> knee               q1
  thigh:     {from: RGTR, to: RKNE}              # hip (trochanter) -> knee    q2
  pelvis:    {from: RGTR, to: L1}                # hip -> thoraco-lumbar joint q3
  trunk:     {from: L1, to: RSHO}                # thoraco-lumbar -> shoulder  q4
  upper_arm: {from: RSHO, to: RELB}              # shoulder -> elbow           q5
  forearm:   {from: RELB, to: [HDL_R, HDL_L]}    # elbow -> hand on the handle q7
  # optional per segment: offset_deg, added to the angle (a marker line off the axis)
handle: [HDL_R, HDL_L]
forces:                # force (N) = sign * scale * (value - offset), ergometer frame
  # the rower's force ON the handle (pull = -y, DESIGN.md section 1): a chain load cell
  # that reads its tension positive needs sign -1
  handle_fy: {channel: HANDLE_F, scale: 1.0, offset: 0.0, sign: -1}
  handle_fz: {channel: HANDLE_FZ, scale: 1.0, offset: 0.0, sign: 1}   # optional (else 0 N)
  seat_fz:   {channel: SEAT_FZ, scale: 1.0, offset: 0.0, sign: 1}     # seat on the pelvis, up
