<?xml version="1.0" encoding="UTF-8"?>
<component type="desktop-application">
  <id>org.rephoto.Rephoto</id>
  <metadata_license>CC0-1.0</metadata_license>
  <project_license>LicenseRef-proprietary</project_license>
  <name>Rephoto</name>
  <summary>Line up a vintage photograph with a modern one of the same place</summary>
  <description>
    <p>
      Rephoto is for re-photography: you show it a vintage photograph and a modern photograph of the
      same place, mark a few corresponding lines on both, and it bends the modern photograph onto the
      vintage one with an As-Affine-As-Possible warp, live while you edit.
    </p>
    <ul>
      <li>vintage and modern photos side by side, with editable line pairs and undo for every edit</li>
      <li>a live warped overlay: blend, difference, checker, swipe and flicker comparisons</li>
      <li>export of the warped photo and of comparison pictures at full resolution</li>
      <li>a command line for the same warps, composites and meshes in scripts</li>
    </ul>
  </description>
  <launchable type="desktop-id">org.rephoto.Rephoto.desktop</launchable>
  <provides>
    <binary>rephoto</binary>
  </provides>
  <categories>
    <category>Graphics</category>
    <category>Photography</category>
  </categories>
  <content_rating type="oars-1.1"/>
  <releases>
    <release version="0.1.0" date="2026-12-15"/>
  </releases>
</component>
