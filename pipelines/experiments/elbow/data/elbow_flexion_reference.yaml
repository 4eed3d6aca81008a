# Experimental reference of the elbow torque-angle comparison (see README.md beside this file).
citation: >-
  The paper (Stojanovic & Kojic, section 3.2, Fig. 7) compares with Buchanan TS (1995) Evidence
  that maximum muscle stress is not a constant: differences in specific tension in elbow flexors
  and extensors. Med Eng Phys 17(7):529-536. The tabulated values used here are secondary: read
  from the public DAS3 (Dynamic Arm Simulator) MATLAB file make_isometric_curves.m, which labels
  them "Buchanan" and "Amis" and takes them from Holzbaur KRS, Murray WM, Delp SL (2005) A model
  of the upper extremity for simulating musculoskeletal surgery and analyzing neuromuscular
  control. Ann Biomed Eng 33(6):829-840 (README.md).
note: >-
  Maximal voluntary isometric elbow-flexion moments of whole elbow flexor groups (all flexors
  acting) against the model's biceps alone; the model is expected to be far weaker (README.md).
  The shape criterion (peak angle) is always checked; the magnitude error is reported, not
  scored.
tables:
  - file: elbow_flexion_buchanan.csv
    label: Buchanan (as tabulated in DAS3 after Holzbaur et al. 2005)
  - file: elbow_flexion_amis.csv
    label: Amis (as tabulated in DAS3 after Holzbaur et al. 2005)
good_range_deg: [30, 110]         # where the paper says its model matches experiment (section 3.2)
peak_angle_range_deg: [70, 115]   # acceptance window around the experimental peak near 90 deg
