target_type: 'checkerboard' #gridtype
targetCols: 6
targetRows: 7
rowSpacingMeters: 0.06
colSpacingMeters: 0.06
