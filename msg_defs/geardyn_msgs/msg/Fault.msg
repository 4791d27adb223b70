# One fault in force in the virtual gearbox (ground truth for condition monitoring).

string kind       # e.g. "root_crack", "spall", "chipped_tooth", "missing_tooth", "eccentricity"
string gear       # "pinion" or "gear"
int32 tooth       # physical tooth number (0 .. teeth - 1, see GroundTruth), -1 for a whole-gear fault
float64 size      # the fault's size in size_unit (e.g. crack depth)
string size_unit  # SI unit of size ("m", "rad", "1")
