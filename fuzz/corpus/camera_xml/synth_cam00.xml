<?xml version="1.0"?>
<opencv_storage>
<camera_name>cam00</camera_name>
<image_width>1280</image_width>
<image_height>1024</image_height>
<camera_matrix type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    1.0837597803335027e+03 0. 6.4401803876455085e+02 0.
    1.0822447575405799e+03 5.1244609777602443e+02 0. 0. 1.</data></camera_matrix>
<distortion_coefficients type_id="opencv-matrix">
  <rows>5</rows>
  <cols>1</cols>
  <dt>d</dt>
  <data>
    4.4727353634440414e-02 4.4812871235999474e-02
    -2.2524743817263184e-04 -3.0707560174076276e-05 0.</data></distortion_coefficients>
<rvec type_id="opencv-matrix">
  <rows>3</rows>
  <cols>1</cols>
  <dt>d</dt>
  <data>
    1.4650818186937298e+00 1.4278211319927379e+00
    -1.0170450584138508e+00</data></rvec>
<tvec type_id="opencv-matrix">
  <rows>3</rows>
  <cols>1</cols>
  <dt>d</dt>
  <data>
    0. 1.0396005762331502e+00 4.1461640357450831e+00</data></tvec>
</opencv_storage>
