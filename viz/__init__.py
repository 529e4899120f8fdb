"""Views of runs and campaigns: meshcat scenes, matplotlib figures. Reads hneuro; nothing in hneuro
imports it but the command line."""
