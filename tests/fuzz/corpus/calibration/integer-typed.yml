%YAML:1.0
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: u
   data: [ 200, 0, 100, 0, 200, 90, 0, 0, 1 ]
distortion_coefficients: [0, 0, 0, 0]
