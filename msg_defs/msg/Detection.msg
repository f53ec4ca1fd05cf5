# One detector output box in pixels.

float32 x1
float32 y1
float32 x2
float32 y2
string label             # class name / phrase, matched against the query
float32 score            # confidence in [0, 1]
