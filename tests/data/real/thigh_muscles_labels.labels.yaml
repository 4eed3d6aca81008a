# Label table of thigh_muscles_labels.nii.gz (myomesh label-table format, docs/imaging.md).
# The source gives no muscle names: each label is named by its leg and its number within
# the leg (ids 1-11 right leg, 12-22 left leg; id n and id n + 11 are the same muscle of
# the two legs; ids 5 and 16 are absent). How the sides were decided: README.md.
labels:
  - {id: 1, name: right_muscle_01, role: muscle}
  - {id: 2, name: right_muscle_02, role: muscle}
  - {id: 3, name: right_muscle_03, role: muscle}
  - {id: 4, name: right_muscle_04, role: muscle}
  - {id: 6, name: right_muscle_06, role: muscle}
  - {id: 7, name: right_muscle_07, role: muscle}
  - {id: 8, name: right_muscle_08, role: muscle}
  - {id: 9, name: right_muscle_09, role: muscle}
  - {id: 10, name: right_muscle_10, role: muscle}
  - {id: 11, name: right_muscle_11, role: muscle}
  - {id: 12, name: left_muscle_01, role: muscle}
  - {id: 13, name: left_muscle_02, role: muscle}
  - {id: 14, name: left_muscle_03, role: muscle}
  - {id: 15, name: left_muscle_04, role: muscle}
  - {id: 17, name: left_muscle_06, role: muscle}
  - {id: 18, name: left_muscle_07, role: muscle}
  - {id: 19, name: left_muscle_08, role: muscle}
  - {id: 20, name: left_muscle_09, role: muscle}
  - {id: 21, name: left_muscle_10, role: muscle}
  - {id: 22, name: left_muscle_11, role: muscle}
