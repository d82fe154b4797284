from slameval.cli import main

main()
