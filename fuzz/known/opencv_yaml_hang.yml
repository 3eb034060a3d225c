%YAML:1.tri·3
   co§¼ttttttttttt t:4#ettttttttttttttttttttvtttttttttttttttttttttttttttttttttttttML:1.tri·3
 4#e-5 ]
