%YAML:1.0
camera_matrix: [500, 0, 320, 0, 500, 240, 0, 0, 1]
distortion_coefficients: [0.01, 0, 0, 0]
