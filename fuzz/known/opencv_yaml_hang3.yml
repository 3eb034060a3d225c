%YAML:1.0
----nnnnidth: 1.0
----28
eegm_height: 1024
camera_matrix: opencv