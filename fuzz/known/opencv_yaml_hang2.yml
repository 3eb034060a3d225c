%YAML:1.0%YAMo dåt: d

   col  cïls: 3
   dt: d
  me: -5  c]

