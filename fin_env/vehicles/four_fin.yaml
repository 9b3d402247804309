# Four-fin hover-capable vehicle: the two-fin hull with fore and aft fin pairs (paper-model §7, [ASSUME]).
# Every hull, hydrodynamic and kinematics-set number comes from two_fin.yaml; only the fins differ.
base: two_fin
name: four_fin
description: Two-fin hull with fore and aft pectoral-fin pairs (WANDA-like layout), hover capable.
fin_model:
  fins:
    - name: front_left
      position_m: [0.12, -0.10, 0.0]
    - name: front_right
      position_m: [0.12, 0.10, 0.0]
    - name: rear_left
      position_m: [-0.12, -0.10, 0.0]
    - name: rear_right
      position_m: [-0.12, 0.10, 0.0]
