from dslr.cli import main

main()
